"""Stationary-noise estimation by minima-controlled recursive averaging (MCRA).

Cohen & Berdugo, "Noise estimation by minima controlled recursive averaging for robust speech
enhancement", IEEE Signal Processing Letters 9(1), 2002.  Per bin ``k`` and frame ``l``:

- ``S_f = b * |Y|^2`` (frequency smoothing, b = [1/4, 1/2, 1/4]);
- ``S = alpha_s S + (1 - alpha_s) S_f`` (time smoothing);
- ``S_min``: the minimum of ``S`` over the current window of L frames and the one before it
  (``S_min = min(S_min, S)``, ``S_tmp = min(S_tmp, S)``, and every L frames ``S_min = min(S_tmp, S)``,
  ``S_tmp = S``), so the floor follows the noise up after at most 2 L frames and down at once;
- speech presence ``I = S > delta S_min``, smoothed ``p = alpha_p p + (1 - alpha_p) I``;
- ``lambda = a lambda + (1 - a) |Y|^2`` with ``a = alpha_d + (1 - alpha_d) p``.

The ManyEars C library tests ``S < delta S_min`` with delta 0.01, which never holds once the first
window has passed, so its floor can only fall (its defect 3).  Here the test is Cohen's, delta = 5.
"""

from __future__ import annotations

import numpy as np

from flowears.block import Block, RunContext, StreamMeta
from flowears.blocks import native
from flowears.blocks.native import address as _addr
from flowears.params import Param
from flowears.ports import In, Out, Power, Spectra

SMOOTHING = (0.25, 0.5, 0.25)  # Cohen's w = 1 Hanning window over frequency
CHUNK = 16                     # frames per step of McraEstimator.process: its work arrays stay in cache
FLOOR = 1e-12                  # speech-presence probabilities below this become 0 (no subnormal numbers)


def smooth_frequency(power: np.ndarray, b: tuple[float, float, float] = SMOOTHING,
                     out: np.ndarray | None = None) -> np.ndarray:
    """Smooth power spectra along the last axis with a 3-tap window, renormalised at the edges.

    ``out``, when given, is a float32 array of the same shape that receives the result.
    """
    p = np.ascontiguousarray(power, dtype=np.float32)
    k = p.shape[-1]
    if k < 2:
        return p.copy() if out is None else np.copyto(out, p) or out
    flat = p.reshape(-1)
    res = np.multiply(flat, np.float32(b[1]), out=None if out is None else out.reshape(-1))
    tmp = np.empty(flat.size - 1, dtype=np.float32)
    # shifted sums over the flattened frames (contiguous: fast); each row's two ends are redone below
    res[1:] += np.multiply(flat[:-1], np.float32(b[0]), out=tmp)
    res[:-1] += np.multiply(flat[1:], np.float32(b[2]), out=tmp)
    res = res.reshape(p.shape)
    res[..., 0] = (b[1] * p[..., 0] + b[2] * p[..., 1]) / (b[1] + b[2])
    res[..., -1] = (b[0] * p[..., -2] + b[1] * p[..., -1]) / (b[0] + b[1])
    return res


def power_spectra(spectra: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``|X|^2`` in float32 as ``re^2 + im^2`` (each rounded to float32 first): ``(...)`` float32.

    ``out``, when given, is a float32 array of the same shape that receives the result.
    """
    x = np.asarray(spectra)
    if not np.iscomplexobj(x):
        return np.square(x, dtype=np.float32, out=out)
    power = np.square(x.real, dtype=np.float32, out=out)
    power += np.square(x.imag, dtype=np.float32)
    return power


def _presence_block(alpha: float, floor: float) -> int:
    """Frames per block of :func:`_smooth_presence`'s floor: as many as stay exact and free of subnormals."""
    a, f = np.float32(alpha), np.float32(floor)
    if not a * f < np.spacing(np.float32(1) - a) / 2:
        return 1
    return 32 if a == 0 else int(max(1, min(32, 25 / np.log10(1 / float(a)))))


def _smooth_presence(present: np.ndarray, alpha: float, state: np.ndarray, floor: float,
                     out: np.ndarray, block: int | None = None) -> np.ndarray:
    """``y_t = alpha y_(t-1) + (1 - alpha) x_t`` of a 0/1 indicator along axis 0 from ``y_(-1) = state``, in
    float32, with values below ``floor`` set to 0 after every frame.

    Without the floor a decaying probability would pass through the float32 subnormal range, where
    arithmetic is a hundred times slower.  The floor is applied to blocks of frames at once, which gives
    exactly the numbers of a floor after every frame: a value ``u < floor`` left in place either keeps
    decaying below the floor (and is zeroed at the block's end) or meets an indicator of 1, where
    ``alpha u + (1 - alpha)`` rounds to ``1 - alpha`` as ``0 + (1 - alpha)`` does, because ``alpha floor`` is
    below half a float32 step of ``1 - alpha``.  Blocks are short enough that ``alpha^k floor`` stays a
    normal number.  When ``alpha`` is too close to 1 for that, the floor goes after every frame.
    ``block`` is :func:`_presence_block` of ``alpha`` and ``floor`` (computed when not given).
    """
    a = np.float32(alpha)
    f = np.float32(floor)
    b = np.float32(1) - a
    y = np.multiply(present, b, dtype=np.float32, out=out)
    t = y.shape[0]
    block = _presence_block(alpha, floor) if block is None else block
    tmp = np.empty(y.shape[1:], np.float32)
    keep = np.empty((min(block, t),) + y.shape[1:], bool)
    prev = state
    for lo in range(0, t, block):
        hi = min(t, lo + block)
        for i in range(lo, hi):
            prev = np.add(np.multiply(prev, a, out=tmp), y[i], out=y[i])
        # y * (y >= floor): the values are >= 0 or NaN, so this is exactly y[y < floor] = 0
        rows = y[lo:hi]
        np.multiply(rows, np.greater_equal(rows, f, out=keep[:hi - lo]), out=rows)
    return y


class McraEstimator:
    """MCRA noise estimate of power spectra of any shape ``(..., K)``, frame after frame.

    Parameters
    ----------
    shape : tuple of int
        Per-frame shape, e.g. ``(M, K)``.
    alpha_s : float
        Time smoothing of the power used for minimum tracking.
    alpha_p : float
        Smoothing of the speech-presence indicator.
    alpha_d : float
        Noise update rate while speech is absent.
    window : int
        L, frames per minimum-search window (the minimum spans L to 2 L frames).
    delta : float
        Speech is present where ``S > delta * S_min``.

    Notes
    -----
    :meth:`process` gives the same result whatever the number of frames per call.
    """

    def __init__(self, shape: tuple[int, ...], alpha_s: float = 0.95, alpha_p: float = 0.2,
                 alpha_d: float = 0.95, window: int = 150, delta: float = 5.0) -> None:
        if window < 1:
            raise ValueError("the MCRA window must hold at least one frame")
        self.shape = tuple(shape)
        self.alpha_s, self.alpha_p, self.alpha_d = float(alpha_s), float(alpha_p), float(alpha_d)
        self.window, self.delta = int(window), float(delta)
        self._block = _presence_block(self.alpha_p, FLOOR)
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next frame starts the estimate."""
        z = np.zeros(self.shape, dtype=np.float32)
        self.s, self.s_min, self.s_tmp, self.p, self.noise = z, z.copy(), z.copy(), z.copy(), z.copy()
        self.frames = 0
        self._work: np.ndarray | None = None     # (2, CHUNK) + shape float32 work arrays, made once
        self._mins: np.ndarray | None = None     # (CHUNK, 2) + shape: S_min and S_tmp of each frame
        self._flags: np.ndarray | None = None
        self._pair: np.ndarray | None = None     # (2,) + shape: S_min, S_tmp (the attributes are its rows)
        self._state: np.ndarray | None = None    # (5,) + shape: the one-frame kernel's S, S_min, S_tmp, P, noise
        self._consts_for: tuple | None = None

    def process(self, power: np.ndarray) -> np.ndarray:
        """Noise estimates after each frame.

        Parameters
        ----------
        power : numpy.ndarray
            ``(T,) + shape`` power spectra ``|Y|^2``.

        Returns
        -------
        numpy.ndarray
            ``(T,) + shape`` float32 noise power, the estimate after frame t.
        """
        y = np.asarray(power, dtype=np.float32)
        t = y.shape[0]
        if t == 0:
            return np.zeros(y.shape, np.float32)
        if y.shape[1:] != self.shape:
            raise ValueError(f"power frames must be {self.shape}, got {y.shape[1:]}")
        out = np.empty(y.shape, np.float32)
        if t == 1 and self.frames > 0 and self.shape[-1] >= 2 and self._frame_compiled(y[0], out[0]):
            return out
        # Chunks of a few frames, one after the other (the estimate does not depend on how frames are
        # grouped), so that the work arrays stay in the processor's cache between the steps.
        for lo in range(0, t, CHUNK):
            self._process(y[lo:lo + CHUNK], out[lo:lo + CHUNK])
        return out

    def _process(self, y: np.ndarray, out: np.ndarray) -> None:
        """:meth:`process` of ``t <= CHUNK`` frames, into ``out``."""
        t = y.shape[0]
        if self._work is None:     # work arrays kept from call to call: no page faults for fresh arrays
            self._work = np.empty((2, CHUNK) + self.shape, np.float32)
            self._mins = np.empty((CHUNK, 2) + self.shape, np.float32)
            self._flags = np.empty((CHUNK,) + self.shape, bool)
            self._tmp = np.empty(self.shape, np.float32)
        sf, s = self._work[:, :t]
        s_min = self._mins[:t, 0]
        smooth_frequency(y, out=sf)
        first = self.frames == 0
        if first:  # start from the first frame itself rather than from zero
            self.s = sf[0].copy()
            self.s_min = sf[0].copy()
            self.s_tmp = sf[0].copy()
            self.noise = y[0].copy()
        self._smooth_and_minima(sf, s, self._mins[:t])
        last = self._mins[t - 1].copy()                 # S_min and S_tmp after the last frame, as a pair
        # speech presence I = S > delta S_min, then its smoothing p (sf is free again: it holds both)
        present = np.greater(s, np.multiply(s_min, np.float32(self.delta), out=sf), out=self._flags[:t])
        p = _smooth_presence(present, self.alpha_p, self.p, FLOOR, out=sf, block=self._block)
        # noise update rate: alpha_d, but never slower than the running mean of the frames seen so far, so
        # that the estimate starts as an average of the first frames rather than one frame's periodogram
        n = self.frames + np.arange(t, dtype=np.float64)
        base = np.minimum(self.alpha_d, n / (n + 1)).astype(np.float32).reshape((t,) + (1,) * (y.ndim - 1))
        rate = np.multiply(1 - base, p, out=s_min)
        rate += base                                                                   # (T, ...)
        np.subtract(np.float32(1), rate, out=out)
        out *= y
        lam = self.noise
        tmp = self._tmp
        for i in range(t):
            if first and i == 0:
                out[0] = lam
            else:
                lam = np.add(np.multiply(rate[i], lam, out=tmp), out[i], out=out[i])
        self.noise = lam.copy()   # copies: the caller owns the returned frames
        self.s, self.s_min, self.s_tmp, self.p = s[-1].copy(), last[0], last[1], p[-1].copy()
        self._pair = last
        self.frames += t

    def _frame_compiled(self, y: np.ndarray, out: np.ndarray) -> bool:
        """One frame after the first through ``_noise.c`` (the same operations, the same bits), into ``out``;
        False when the library is not available.  The state then lives in one ``(5,) + shape`` array whose rows
        are the attributes (views), which the numpy path reads as it reads its own."""
        lib = native.library()
        if lib is None:
            return False
        st = self._state
        if st is None:
            st = self._state = np.empty((5,) + self.shape, np.float32)
        views = (self.s, self.s_min, self.s_tmp, self.p, self.noise)
        if any(v.base is not st for v in views):
            for row, v in zip(st, views):
                row[...] = v
            self.s, self.s_min, self.s_tmp, self.p, self.noise = st
            self._pair = None
        n = self.frames
        base = np.float32(min(self.alpha_d, n / (n + 1)))
        consts = self._consts
        consts[11], consts[12] = base, np.float32(1) - base
        y = np.ascontiguousarray(y, dtype=np.float32)
        native.check(lib.flowears_mcra_frame(_addr(y), st[0].size // self.shape[-1], self.shape[-1], _addr(st),
                                             _addr(consts), int(n % self.window == 0), _addr(out)))
        self.frames += 1
        return True

    @property
    def _consts(self) -> np.ndarray:
        """The kernel's float32 constants, as numpy computes them from the parameters (base: per frame)."""
        key = (self.alpha_s, self.alpha_p, self.delta)
        if self._consts_for != key:
            b = SMOOTHING
            a_s, a_p = np.float32(self.alpha_s), np.float32(self.alpha_p)
            self._consts_arr = np.array([b[0], b[1], b[2], b[1] + b[2], b[0] + b[1], a_s, 1 - a_s,
                                         self.delta, a_p, np.float32(1) - a_p, FLOOR, 0, 0], np.float32)
            self._consts_for = key
        return self._consts_arr

    def _smooth_and_minima(self, sf: np.ndarray, s: np.ndarray, mins: np.ndarray) -> None:
        """Time smoothing ``S`` of ``sf`` into ``s``, and its running minima into ``mins`` (``S_min`` and
        ``S_tmp`` of each frame, ``(t, 2, ...)``; the window restarts every L frames), in one frame loop of
        whole-frame float32 operations, the same for any batching.  (scipy's lfilter gives the same ``S``
        but is several times slower on thousands of short columns.)

        Between restarts ``S_min = min(S_min, S)`` and ``S_tmp = min(S_tmp, S)`` are one call on the pair;
        at a restart ``S_min = min(S_tmp, S)`` and ``S_tmp = S``.
        """
        a = np.float32(self.alpha_s)
        y = np.multiply(sf, 1 - a, dtype=np.float32, out=s)        # (1 - alpha_s) S_f, then S in place
        tmp = self._tmp
        pair = self._pair
        if pair is None or self.s_min.base is not pair or self.s_tmp.base is not pair:
            pair = np.stack([self.s_min, self.s_tmp])         # the state was set from outside the pair
        prev = self.s
        for i in range(y.shape[0]):
            prev = np.add(np.multiply(prev, a, out=tmp), y[i], out=y[i])
            n = self.frames + i                     # global index of frame i
            if n > 0 and n % self.window == 0:      # a new window: forget the one before the last
                np.minimum(pair[1], prev, out=mins[i, 0])
                mins[i, 1] = prev
            else:
                np.minimum(pair, prev, out=mins[i])
            pair = mins[i]


class Mcra(Block):
    """Stationary noise of each microphone by MCRA (Cohen & Berdugo 2002): paper section 2.1."""

    cost = 1.0  # relative CPU per frame, for flowears.stages

    spectra = In(Spectra("M", "K"), doc="STFT frames")
    noise = Out(Power("M", "K"), doc="stationary noise power per bin, |X|^2 units")
    alpha_s = Param(float, default=0.95, gt=0, lt=1, doc="time smoothing of the power for minimum tracking")
    alpha_p = Param(float, default=0.2, ge=0, lt=1, doc="smoothing of the speech-presence indicator")
    alpha_d = Param(float, default=0.95, gt=0, lt=1, tunable=True,
                    doc="noise update rate per frame while speech is absent")
    delta = Param(float, default=5.0, gt=1, tunable=True,
                  doc="speech present where the smoothed power exceeds delta x minimum")
    window = Param(float, default=1.6, gt=0, unit="s",
                   doc="minimum-search window L as a time (1.6 s: ManyEars' 150 frames of 512 at 48 kHz)")
    window_frames = Param(int, default=None, ge=1, nullable=True,
                          doc="L in frames; overrides window when set")

    def frames_per_window(self, meta: StreamMeta) -> int:
        """L in frames for this stream."""
        if self.window_frames is not None:
            return int(self.window_frames)
        rate = meta.frame_rate
        if rate is None:
            return 150
        return max(1, int(round(self.window * rate)))

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        shape = (ctx.sizes["M"], ctx.sizes["K"])
        self._est = McraEstimator(shape, self.alpha_s, self.alpha_p, self.alpha_d,
                                  self.frames_per_window(ctx.meta), self.delta)
        self._power = np.empty((0,) + shape, np.float32)

    def retuned(self, changed: dict) -> None:
        self._est.alpha_d, self._est.delta = float(self.alpha_d), float(self.delta)

    def reset(self) -> None:
        self._est.reset()

    def process(self, spectra: np.ndarray) -> dict[str, np.ndarray]:
        t = spectra.shape[0]
        if self._power.shape[0] < t:
            self._power = np.empty((t,) + self._est.shape, np.float32)
        # the estimator keeps no reference to the power it is given: one buffer serves every call
        return {"noise": self._est.process(power_spectra(spectra, out=self._power[:t]))}


__all__ = ["Mcra", "McraEstimator", "power_spectra", "smooth_frequency"]
