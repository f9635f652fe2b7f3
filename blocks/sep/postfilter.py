"""Multi-source post-filter of Valin, Rouat & Michaud (IROS 2004): ManyEars eq 43.

For each separated source ``Y_s`` the noise is the sum of a stationary part (MCRA
on that source, Cohen & Berdugo 2002), the leakage of the other separated sources
(``eta`` times their smoothed powers) and, optionally, the reverberation of the
source's own past output. From it, an optimally-modified log-spectral amplitude gain
(Ephraim & Malah 1985; Cohen's OM-LSA) with a speech-presence probability built from
local, global and frame averages of the a-priori SNR gives ``Z_s = G_s Y_s``.

What differs from the C library (docs/blocks/separation.md gives the reasons):

* MCRA follows the noise up as well as down (its speech test ``S / S_min > delta``
  works; ManyEars C only ever let the floor go down), and its minimum window is in
  seconds, not frames.
* The averaging windows are normalised Hann windows, and the frame average is the
  mean over the band, so the thresholds do not depend on the frame length.
* The a-priori SNR is the decision-directed estimate with the previous frame's
  clean-speech estimate, ``|G_H1 Y|^2 (l-1) / lambda(l)``, and is floored at -30 dB.
* ``G_H1`` is capped at 1 and ``exp(E1(v) / 2)`` comes from a table built with
  ``scipy.special.exp1`` (the direct call costs more than the whole post-filter).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flowears.block import Block, RunContext, StreamMeta
from flowears.blocks import native
from flowears.blocks.native import address as _addr
from flowears.blocks.sep.steering import check_stream, slot_runs
from flowears.params import Param
from flowears.ports import In, Out, Power, SourcePower, SourceSpectra, Tracks

_TINY = np.float32(1e-30)   # floor of every power in a denominator
_XI_MIN = np.float32(1e-3)  # a-priori SNR floor (-30 dB)
_CHUNK = 16  # frames stepped together: the arrays of a few frames stay in the CPU cache
_FIRST_FRAME_NOISE = np.float32(0.01)  # a new source's noise without a microphone estimate (-20 dB)


def hann_weights(length: int) -> np.ndarray:
    """A Hann window without zero end points, normalised to sum 1: ``(length,)`` float32."""
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(1, length + 1) / (length + 1))
    return (w / w.sum()).astype(np.float32)


_DEFAULT_TABLE = Path(__file__).with_name("half_exp1.npy")  # (2, 2048) float32: f, df of HalfExp1()


def half_exp1_table(u: np.ndarray) -> np.ndarray:
    """``(2, n)`` float32: ``E1(exp(u)) / 2`` on the grid ``u`` (``(n,)``, ln of the argument) and its steps.

    The last value is set to 0 (the end of the table) and the last step is 0.
    """
    import scipy.special

    f = 0.5 * scipy.special.exp1(np.exp(u))
    f[-1] = 0.0
    return np.stack([f, np.append(np.diff(f), 0.0)]).astype(np.float32)


class HalfExp1:
    """``E1(v) / 2`` for ``v >= 0`` by interpolation on a log grid built with ``scipy.special.exp1``.

    Linear interpolation in ``ln v`` on 2048 points over ``[1e-12, 40]`` is within 2e-5 of the
    exact value there (``tests/blocks/sep`` checks it); below ``1e-12`` it holds the value at
    ``1e-12`` (such bins get the minimum gain anyway), above 40 it is 0 (``E1(40) < 1e-19``).
    A direct ``scipy.special.exp1`` call on 1026 values costs more than the whole post-filter.
    """

    def __init__(self, v_min: float = 1e-12, v_max: float = 40.0, points: int = 2048) -> None:
        u = np.linspace(np.log(v_min), np.log(v_max), points)
        if (v_min, v_max, points) == (1e-12, 40.0, 2048):
            # the default table, as scipy builds it (tests/blocks/sep checks): scipy.special takes a
            # fifth of a second to import, more than the post-filter's whole start
            self.f, self.df = np.load(_DEFAULT_TABLE)
        else:
            self.f, self.df = half_exp1_table(u)
        self.u0, self.inv_du, self.last = np.float32(u[0]), np.float32(1 / (u[1] - u[0])), points - 1
        self.v_min = np.float32(v_min)
        # for the C kernel (_postfilter.c): f and df as one (2, points) block, and u0, 1/du, last
        self.table = np.ascontiguousarray(np.stack([self.f, self.df]), dtype=np.float32)
        self.consts = np.array([self.u0, self.inv_du, self.last], np.float32)

    def __call__(self, v: np.ndarray) -> np.ndarray:
        pos = np.log(np.maximum(v, self.v_min, dtype=np.float32))
        pos -= self.u0
        pos *= self.inv_du
        np.minimum(pos, np.float32(self.last), out=pos)
        i = pos.astype(np.intp)
        pos -= np.trunc(pos)   # = pos - i, exactly, without a float64 round trip
        return self.f[i] + pos * self.df[i]


def _c_blocks(*arrays: np.ndarray) -> bool:
    """Whether every array is float32 in one C-order block, as the post-filter's kernels read them."""
    return all(a.dtype == np.float32 and a.flags.c_contiguous for a in arrays)


def smooth(x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Weighted average along the last axis with mirrored ends (the spectrum's own symmetry)."""
    if h.size == 1:
        return x * h[0]
    if h.size == 3:  # the common case, without scipy's call overhead
        lib = native.library()
        if (lib is not None and x.dtype == np.float32 and h.dtype == np.float32 and x.flags.c_contiguous
                and h.flags.c_contiguous and x.ndim and x.shape[-1] >= 2):
            out = np.empty(x.shape, np.float32)       # the same float32 steps in C (_postfilter.c)
            if x.size:
                native.check(lib.flowears_pf_smooth3(_addr(x), x.size // x.shape[-1], x.shape[-1], _addr(h),
                                                     _addr(out)))
            return out
        out = x * h[1]
        out[..., 1:] += h[0] * x[..., :-1]
        out[..., :-1] += h[2] * x[..., 1:]
        out[..., 0] += h[0] * x[..., 1]
        out[..., -1] += h[2] * x[..., -2]
        return out
    half = h.size // 2
    if h.size % 2 == 0 or half >= x.shape[-1] or not np.array_equal(h, h[::-1]):
        from scipy.ndimage import convolve1d

        return convolve1d(x, h, axis=-1, mode="mirror")
    return symmetric_average(x, h)


def symmetric_average(x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``scipy.ndimage.convolve1d(x, h, axis=-1, mode="mirror")`` for a symmetric ``h`` of odd length, same bits.

    The same double-precision operations in ndimage's order (the centre tap, then each pair of
    mirror-image taps from the outermost in), without importing scipy.ndimage (a sixth of a second) for
    it: in C where the block library's kernels are built (``blocks/sep/_average.c``), else in numpy (three
    calls per tap).  ``x`` is float32; ``h`` is float32 and shorter than twice the last axis of ``x``.
    """
    half, k = h.size // 2, x.shape[-1]
    lib = native.library()
    if lib is not None:
        x32 = np.ascontiguousarray(x, dtype=np.float32)
        h32 = np.ascontiguousarray(h, dtype=np.float32)
        out = np.empty(x32.shape, np.float32)
        if x32.size:
            native.check(lib.flowears_symmetric_average(_addr(x32), x32.size // k, k, _addr(h32), half,
                                                        _addr(out)))
        return out
    w = h.astype(np.float64)
    xd = np.pad(x.astype(np.float64), [(0, 0)] * (x.ndim - 1) + [(half, half)], mode="reflect")
    out = xd[..., half:half + k] * w[half]
    for j in range(half, 0, -1):
        pair = np.add(xd[..., half - j:half - j + k], xd[..., half + j:half + j + k])
        pair *= w[half - j]
        out += pair
    return out.astype(np.float32)


# Rows of the per-slot state array: MCRA (smoothed power, its minimum, the running minimum of the
# window, speech probability, noise), leakage smoothing, reverberation, xi/(1+xi) and the clean-speech
# power estimate of the previous frame, the time-smoothed xi, and the previous output power.
_S, _SMIN, _STMP, _PMCRA, _LSTAT, _Z, _LREV, _R, _SH1, _XIS, _POUT = range(11)
_NSTATE = 11


class MultiSourcePostFilter:
    """The post-filter over track slots, vectorised over bins, recursive over frames.

    Parameters
    ----------
    slots, bins : int
        S track slots and K bins.
    frame_rate : float
        Frames per second (sets the MCRA minimum window in frames).
    eta, alpha_s : float
        Leakage level and smoothing of the other sources' powers.
    mcra_alpha_s, mcra_alpha_p, mcra_alpha_d, mcra_delta, mcra_window : float
        MCRA time smoothing, speech-probability smoothing, noise smoothing, speech
        threshold on ``S / S_min`` and minimum-search window (seconds).
    reverb_level, reverb_decay : float
        Weight ``1/delta`` (0: off) and per-frame decay ``gamma`` of the reverberation estimate.
    alpha_zeta : float
        Weight of the new a-priori SNR in the recursive local/global/frame averages.
    theta_local, theta_global, theta_frame : float
        A-priori SNR at which each speech-presence factor is 1/2.
    local_bins, global_bins : int
        Hann window widths of the local and global averages.
    q_max, g_min, alpha_p_min : float
        Maximum a-priori speech-absence probability, gain when speech is absent, and
        least weight of the new SNR in the decision-directed estimate.
    """

    def __init__(self, slots: int, bins: int, frame_rate: float, eta: float = 0.1, alpha_s: float = 0.7,
                 mcra_alpha_s: float = 0.8, mcra_alpha_p: float = 0.2, mcra_alpha_d: float = 0.95,
                 mcra_delta: float = 5.0, mcra_window: float = 1.6, reverb_level: float = 0.0,
                 reverb_decay: float = 0.3, alpha_zeta: float = 0.5, theta_local: float = 0.01,
                 theta_global: float = 0.1, theta_frame: float = 0.5, local_bins: int = 3,
                 global_bins: int = 31, q_max: float = 0.9, g_min: float = 0.3,
                 alpha_p_min: float = 0.5) -> None:
        f32 = np.float32
        self.s, self.k = slots, bins
        self.eta, self.alpha_s = f32(eta), f32(alpha_s)
        self.mcra = (f32(mcra_alpha_s), f32(mcra_alpha_p), f32(mcra_alpha_d), f32(mcra_delta))
        self.window_frames = max(1, int(round(mcra_window * frame_rate)))
        self.reverb_level, self.reverb_decay = f32(reverb_level), f32(reverb_decay)
        self.alpha_zeta = f32(alpha_zeta)
        self.theta2 = tuple(f32(t * t) for t in (theta_local, theta_global, theta_frame))
        self.h_local, self.h_global = hann_weights(local_bins), hann_weights(global_bins)
        self.odds_max = f32(q_max / (1 - q_max))
        self.log_gmin = f32(np.log(g_min))
        self.alpha_p_min = f32(alpha_p_min)
        self.half_e1 = HalfExp1()
        self.b_mcra = hann_weights(3)
        # the recursions' weights, in float32 as the state they scale
        a_s, a_p, a_d, delta = self.mcra
        self._c_mcra = (1 - a_s, 1 - a_p, 1 - a_d, delta)
        self._c_z = 1 - self.alpha_s
        self._buf: dict[int, dict[str, np.ndarray]] = {}
        self.reset()

    def reset(self) -> None:
        """All slots empty."""
        self.state = np.zeros((_NSTATE, self.s, self.k), np.float32)
        self.count = np.zeros(self.s, np.int64)
        self.ids = np.full(self.s, -1, np.int64)

    def _seed(self, rows: np.ndarray, power: np.ndarray, noise: np.ndarray | None) -> None:
        """Start the slots ``rows`` afresh, from a microphone noise estimate when there is one.

        Without one, the noise starts 20 dB under the source's first frame with speech taken as
        present: a track begins when its source is heard, so that frame is mostly source, and MCRA
        starting from it would mute the source until the first pause (a noise estimate that starts
        low is corrected at the end of the first minimum window instead).
        """
        st = self.state
        st[:, rows] = 0
        if noise is None:
            first = np.maximum(smooth(power[rows], self.b_mcra), _TINY)
            st[_S, rows] = first
            for i in (_SMIN, _STMP, _LSTAT):
                st[i, rows] = first * _FIRST_FRAME_NOISE
            st[_PMCRA, rows] = 1
        else:
            seed = np.maximum(np.broadcast_to(noise, (rows.size, self.k)), _TINY)
            for i in (_S, _SMIN, _STMP, _LSTAT):
                st[i, rows] = seed
        self.count[rows] = 0

    def _work(self, n: int, frames: int) -> dict[str, np.ndarray]:
        """Work arrays for ``n`` active slots and runs of up to ``frames`` frames (grown on demand)."""
        b = self._buf.get(n)
        if b is None or b["xi"].shape[0] < frames:
            f32 = np.float32
            t = max(frames, _CHUNK)
            b = self._buf[n] = {name: np.empty((t, n, self.k), f32) for name in ("xi", "v", "lg", "xs")}
            b.update({name: np.empty((n, self.k), f32) for name in ("t1", "t2", "t3", "lam", "inv", "gamma")})
            b["above"] = np.empty((n, self.k), bool)
        return b

    def _mcra(self, st: np.ndarray, power: np.ndarray, smoothed: np.ndarray, restart: np.ndarray | None,
              b: dict[str, np.ndarray]) -> None:
        """One MCRA step (Cohen & Berdugo 2002) on the gathered state ``st``; updates it in place.

        ``smoothed`` is ``power`` averaged over 3 bins; ``restart`` the slots whose minimum-search
        window starts again this frame (None: none).
        """
        c_s, c_p, c_d, delta = self._c_mcra
        t1, t2 = b["t1"], b["t2"]
        s = st[_S]
        s += np.multiply(np.subtract(smoothed, s, out=t1), c_s, out=t1)   # S = a_s S + (1 - a_s) S_f
        if restart is not None:  # a new minimum-search window: S_min from the last window, S_tmp restarts
            r = restart[:, None]
            st[_SMIN] = np.where(r, np.minimum(st[_STMP], s), np.minimum(st[_SMIN], s))
            st[_STMP] = np.where(r, s, np.minimum(st[_STMP], s))
        else:
            np.minimum(st[_SMIN], s, out=st[_SMIN])
            np.minimum(st[_STMP], s, out=st[_STMP])
        p = st[_PMCRA]                                                  # speech probability
        above = np.greater(s, np.multiply(st[_SMIN], delta, out=t1), out=b["above"])
        p += np.multiply(np.subtract(above, p, out=t1), c_p, out=t1)
        np.maximum(p, _TINY, out=p)                                     # 0.2^n would turn subnormal
        lam = st[_LSTAT]                                                # smoothing a_d + (1 - a_d) p
        np.multiply(np.subtract(1, p, out=t1), c_d, out=t1)
        lam += np.multiply(t1, np.subtract(power, lam, out=t2), out=t1)

    def _gain(self, xs: np.ndarray, xi: np.ndarray, v: np.ndarray, log_gh1: np.ndarray) -> np.ndarray:
        """Speech presence and the OM-LSA gain from ``(..., K)`` arrays of any leading shape.

        Cohen's OM-LSA with Valin's sigmoid ``1 / (1 + (theta / zeta)^2)``. The averages over bins
        commute with the recursive time smoothing, so one smoothed ``xs`` serves all three.
        """
        t_l, t_g, t_f = self.theta2
        zl, zg, zf = smooth(xs, self.h_local), smooth(xs, self.h_global), xs.mean(axis=-1)
        lib = native.library()
        if lib is not None and _c_blocks(zl, zg, zf, xi, v, log_gh1):   # the steps between the exponentials in C
            e = np.exp(-v)
            arg = np.empty(xs.shape, np.float32)
            consts = np.array([t_l, t_g, t_f, _TINY, self.odds_max, self.log_gmin], np.float32)
            native.check(lib.flowears_pf_gain_arg(_addr(zl), _addr(zg), _addr(zf), _addr(xi), _addr(e),
                                                  _addr(log_gh1), zf.size, xs.shape[-1], _addr(consts), _addr(arg)))
            return np.exp(arg)
        inv_presence = (1 + t_l / np.maximum(zl * zl, _TINY)) * (1 + t_g / np.maximum(zg * zg, _TINY))
        inv_presence *= (1 + t_f / np.maximum(zf * zf, _TINY))[..., None]
        odds = np.minimum(inv_presence - 1, self.odds_max)            # q / (1 - q), q <= q_max
        p = 1 / (1 + odds * (1 + xi) * np.exp(-v))
        return np.exp(self.log_gmin + p * (log_gh1 - self.log_gmin))

    def _log_gain(self, xi: np.ndarray, v: np.ndarray, pw: np.ndarray, xs: np.ndarray, sh1: np.ndarray,
                  r: np.ndarray, t1: np.ndarray, log_gh1: np.ndarray, a_zeta: np.float32) -> np.ndarray:
        """The frame's log LSA gain (into ``log_gh1``), clean-speech power ``sh1`` and smoothed ``xs``, in place."""
        lib = native.library()
        if lib is not None and _c_blocks(xi, v, pw, xs, sh1, r, t1, log_gh1):   # the table and the floor in C
            half = self.half_e1
            lr = np.log(r)
            lv = np.log(np.maximum(v, half.v_min, dtype=np.float32))
            native.check(lib.flowears_pf_log_gain(_addr(lr), _addr(lv), 1, r.size, _addr(half.table),
                                                  half.table.shape[1], _addr(half.consts), _addr(log_gh1), _addr(t1)))
            np.multiply(np.exp(t1, out=t1), pw, out=sh1)
            xs += np.multiply(np.subtract(xi, xs, out=t1), a_zeta, out=t1)
            return log_gh1
        np.log(r, out=t1)
        t1 += self.half_e1(v)
        np.minimum(t1, 0, out=log_gh1)                                 # LSA gain under speech presence
        np.multiply(np.exp(np.multiply(log_gh1, 2, out=t1), out=t1), pw, out=sh1)
        xs += np.multiply(np.subtract(xi, xs, out=t1), a_zeta, out=t1)
        return log_gh1

    def _run(self, y: np.ndarray, act: np.ndarray, z: np.ndarray, gain: np.ndarray) -> None:
        """Frames ``y`` ``(L, S, K)`` during which the slots ``act`` hold the same sources.

        Writes ``z`` and ``gain`` ``(L, S, K)`` of those slots. The recursions (MCRA, leakage,
        decision-directed SNR, its time smoothing) go frame by frame; the powers before and, without
        the reverberation term, the speech presence and gain after them take the whole run at once.
        """
        frames, n = y.shape[0], act.size
        b = self._work(n, frames)
        t1, t2, t3, lam, inv, gamma = (b[k] for k in ("t1", "t2", "t3", "lam", "inv", "gamma"))
        yr = y[:, act]
        # + 1e-30: every recursive power settles at or above it in silence, never subnormal (slow).
        power = (yr * np.conj(yr)).real + _TINY
        smoothed = smooth(power, self.b_mcra)
        st = np.ascontiguousarray(self.state[:, act])   # (the C step reads it as one C-order block)
        count = self.count[act]
        restart = (count + np.arange(frames)[:, None]) % self.window_frames == 0      # (L, S')
        any_restart = restart.any(axis=1).tolist()
        xi_all, v_all, lg_all, xs_all = b["xi"], b["v"], b["lg"], b["xs"]
        reverb = self.reverb_level > 0
        g_all = np.empty((frames, n, self.k), np.float32) if reverb else None
        zs, r, sh1, xs = st[_Z], st[_R], st[_SH1], st[_XIS]
        eta, c_z, a_pmin, a_zeta = self.eta, self._c_z, self.alpha_p_min, self.alpha_zeta
        lib = None if reverb else native.library()
        if lib is not None:   # the kernel reads C-order blocks (a gather along the slots is not one)
            consts = np.array([*self._c_mcra, _TINY, c_z, self.eta, a_pmin, _XI_MIN], np.float32)
            flags = restart.astype(np.uint8)
            power, smoothed = np.ascontiguousarray(power), np.ascontiguousarray(smoothed)
        for i in range(frames):
            pw = power[i]
            if lib is not None:   # the same steps in C, up to v (_postfilter.c)
                xi, v = xi_all[i], v_all[i]
                native.check(lib.flowears_pf_recursion(_addr(st), n, self.k, _addr(pw),
                                                       _addr(smoothed[i]),
                                                       _addr(flags[i]) if any_restart[i] else None,
                                                       _addr(consts), _addr(xi), _addr(v)))
                self._log_gain(xi, v, pw, xs, sh1, r, b["t1"], lg_all[i], a_zeta)
                xs_all[i] = xs
                continue
            self._mcra(st, pw, smoothed[i], restart[i] if any_restart[i] else None, b)
            # Noise: stationary + leakage of the other sources (+ reverberation of the own past output).
            zs += np.multiply(np.subtract(pw, zs, out=t1), c_z, out=t1)
            np.multiply(np.subtract(zs.sum(axis=0), zs, out=t1), eta, out=t1)
            np.add(st[_LSTAT], t1, out=lam)
            if reverb:
                lrev = st[_LREV]
                lrev += (1 - self.reverb_decay) * (self.reverb_level * st[_POUT] - lrev)
                lam += lrev
            np.divide(1, np.maximum(lam, _TINY, out=t1), out=inv)
            np.multiply(pw, inv, out=gamma)
            # Decision-directed a-priori SNR; the new estimate weighs more at high SNR (ManyEars).
            a_p = np.minimum(np.add(np.multiply(r, r, out=t1), a_pmin, out=t1), 1, out=t1)
            prior = np.multiply(sh1, inv, out=t2)
            np.maximum(np.subtract(gamma, 1, out=t3), 0, out=t3)
            t3 -= prior
            t3 *= a_p
            xi = np.add(prior, t3, out=xi_all[i])
            np.maximum(xi, _XI_MIN, out=xi)
            np.divide(xi, np.add(1, xi, out=t1), out=r)
            v = np.multiply(gamma, r, out=v_all[i])
            log_gh1 = self._log_gain(xi, v, pw, xs, sh1, r, t1, lg_all[i], a_zeta)
            if reverb:  # the gain feeds the next frame's reverberation estimate
                g_all[i] = self._gain(xs, xi, v, log_gh1)
                st[_POUT] = g_all[i] * g_all[i] * pw
            else:
                xs_all[i] = xs
        self.state[:, act] = st
        self.count[act] = count + frames
        g = g_all if reverb else self._gain(xs_all[:frames], xi_all[:frames], v_all[:frames], lg_all[:frames])
        z[:, act] = yr * g
        gain[:, act] = g

    def step(self, y: np.ndarray, ids: np.ndarray, noise: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """One frame.

        Parameters
        ----------
        y : numpy.ndarray
            ``(S, K)`` complex64 separated spectra.
        ids : numpy.ndarray
            ``(S,)`` int track ids (-1: empty slot).
        noise : numpy.ndarray, optional
            ``(K,)`` stationary noise power of the microphones, used to start a new source's
            noise estimate (otherwise it starts from that source's first frame).

        Returns
        -------
        z, gain : numpy.ndarray
            ``(S, K)`` complex64 post-filtered spectra and ``(S, K)`` float32 gains.
        """
        z, gain = self._frames(y[None], ids[None], None if noise is None else lambda t: noise)
        return z[0], gain[0]

    def _frames(self, y: np.ndarray, ids: np.ndarray, noise) -> tuple[np.ndarray, np.ndarray]:
        """Frames ``y`` ``(T, S, K)`` with slot ids ``(T, S)``; ``noise(t)`` gives frame t's ``(K,)`` noise."""
        t_total = y.shape[0]
        z = np.zeros((t_total, self.s, self.k), np.complex64)
        gain = np.zeros((t_total, self.s, self.k), np.float32)
        for t0, t1 in slot_runs(ids):
            active = ids[t0] >= 0
            new = active & (ids[t0] != self.ids)
            self.ids = ids[t0].copy()
            if new.any():
                power = (y[t0] * np.conj(y[t0])).real + _TINY
                self._seed(np.flatnonzero(new), power, None if noise is None else noise(t0))
            act = np.flatnonzero(active)
            for c0 in range(t0, t1, _CHUNK) if act.size else ():
                c1 = min(c0 + _CHUNK, t1)
                self._run(y[c0:c1], act, z[c0:c1], gain[c0:c1])
        return z, gain

    def process(self, separated: np.ndarray, tracks: np.ndarray, noise: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Frames ``(T, S, K)`` with tracks ``(T, S, 5)`` (and microphone noise ``(T, M, K)``)."""
        ids = np.rint(tracks[:, :, 0]).astype(np.int64)
        y = np.asarray(separated, np.complex64)
        return self._frames(y, ids, None if noise is None else lambda t: noise[t].mean(axis=0))


class PostFilter(Block):
    """Post-filter of the separated sources: stationary noise, leakage and OM-LSA gain (eq 43).

    ``Z = G Y`` per source and bin, with ``G`` from the log-spectral amplitude estimator
    under speech-presence uncertainty; the noise is the source's own stationary noise
    (MCRA) plus ``eta`` times the smoothed power of every other separated source.
    """

    cost = 3.0  # relative CPU per frame, for flowears.stages

    separated = In(SourceSpectra("S", "K"), doc="separated spectra (from sep.Gss or sep.DelayAndSum)")
    tracks = In(Tracks("S"), doc="the tracks the spectra were separated with (slot ids)")
    noise = In(Power("M", "K"), optional=True,
               doc="stationary noise of the microphones (noise.Mcra): starts a new source's noise estimate")
    postfiltered = Out(SourceSpectra("S", "K"), doc="post-filtered spectra, slot order of the tracks")
    gain = Out(SourcePower("S", "K"), doc="the amplitude gain applied, <= 1 (0 for empty slots)")

    eta = Param(float, default=0.1, ge=0, le=1, tunable=True,
                doc="leakage of each other separated source, as a power ratio (ManyEars C: 0.3)")
    alpha_s = Param(float, default=0.7, ge=0, lt=1,
                    doc="smoothing of the other sources' powers for the leakage, per frame (ManyEars C: 0.3)")
    mcra_alpha_s = Param(float, default=0.8, ge=0, lt=1, doc="MCRA time smoothing of the power")
    mcra_alpha_p = Param(float, default=0.2, ge=0, lt=1, doc="MCRA smoothing of the speech probability")
    mcra_alpha_d = Param(float, default=0.95, ge=0, lt=1, doc="MCRA noise smoothing when speech is absent")
    mcra_delta = Param(float, default=5.0, gt=1, doc="MCRA speech threshold on S / S_min")
    mcra_window = Param(float, default=1.6, gt=0, unit="s", doc="MCRA minimum-search window")
    reverb_level = Param(float, default=0.0, ge=0, le=10,
                         doc="weight 1/delta of the reverberation estimate from the source's own past output "
                             "(0: off; ManyEars C: 1)")
    reverb_decay = Param(float, default=0.3, ge=0, lt=1, doc="per-frame decay gamma of the reverberation")
    alpha_zeta = Param(float, default=0.5, gt=0, le=1,
                       doc="weight of the new SNR in the presence averages (ManyEars C: 0.3)")
    theta_local = Param(float, default=0.01, gt=0, doc="local average of xi where its presence factor is 1/2")
    theta_global = Param(float, default=0.1, gt=0, doc="global average of xi where its presence factor is 1/2")
    theta_frame = Param(float, default=0.5, gt=0, doc="frame average of xi where its presence factor is 1/2")
    local_bins = Param(int, default=3, ge=1, le=63, doc="width of the local Hann average, bins")
    global_bins = Param(int, default=31, ge=1, le=255, doc="width of the global Hann average, bins")
    q_max = Param(float, default=0.9, ge=0, lt=1, tunable=True, doc="maximum a-priori probability of speech absence")
    g_min = Param(float, default=0.3, gt=0, le=1, tunable=True, doc="gain when speech is absent (ManyEars C: 0.1)")
    alpha_p_min = Param(float, default=0.5, ge=0, le=1,
                        doc="least weight of the new SNR in the decision-directed a-priori SNR (ManyEars C: 0.07)")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        check_stream(meta, self.type_name)
        return meta

    def start(self, ctx: RunContext) -> None:
        meta = ctx.inputs.get("separated", ctx.meta)
        names = ("eta", "alpha_s", "mcra_alpha_s", "mcra_alpha_p", "mcra_alpha_d", "mcra_delta", "mcra_window",
                 "reverb_level", "reverb_decay", "alpha_zeta", "theta_local", "theta_global", "theta_frame",
                 "local_bins", "global_bins", "q_max", "g_min", "alpha_p_min")
        self._pf = MultiSourcePostFilter(ctx.sizes["S"], ctx.sizes["K"], meta.sample_rate / meta.hop,
                                         **{n: getattr(self, n) for n in names})

    def retuned(self, changed: dict) -> None:
        # the filter holds these as float32 constants (the odds and the log of the floor gain)
        f32, pf = np.float32, self._pf
        pf.eta, pf.odds_max, pf.log_gmin = f32(self.eta), f32(self.q_max / (1 - self.q_max)), f32(np.log(self.g_min))

    def reset(self) -> None:
        self._pf.reset()

    def process(self, separated: np.ndarray, tracks: np.ndarray, noise: np.ndarray | None = None
                ) -> dict[str, np.ndarray]:
        z, gain = self._pf.process(separated, tracks, noise)
        return {"postfiltered": z, "gain": gain}
