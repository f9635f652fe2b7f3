"""Reverberation estimate and a-priori SNR weighting zeta (paper eqs 1 to 4).

Per microphone m, bin k and frame l, starting from zero state (eq 1):

- ``lambda_r = gamma lambda_r' + (1 - gamma) / delta |zeta' X'|^2``          (eq 2, primes: frame l-1)
- ``xi = ((1 - alpha_d) |zeta' X'|^2 + alpha_d P) / (lambda_r + lambda_s)``    (eq 3)
- ``zeta = xi / (xi + 1)``                                                     (eq 4)

with ``lambda_s`` the stationary noise (MCRA).  In eq 3 as printed, ``P = |X|^2``; the ManyEars C
library (whose E_T = 600 was tuned with it) uses the decision-directed form ``P = max(|X|^2 - lambda_s
- lambda_r, 0)``, which gives noise-only bins a weight near 0 instead of about 0.1.  ``posterior``
chooses: ``"subtract"`` (default, as the C library) or ``"paper"``.

Graph wiring: the block's first input is ``noise`` so that a chain ``stft -> noise -> wgt`` feeds the
MCRA estimate to it; the spectra come on a second edge ``stft.spectra -> wgt.spectra``, and the
weights go on with ``wgt -> loc.weights``.
"""

from __future__ import annotations

import numpy as np

from flowears.block import Block, RunContext
from flowears.blocks import native
from flowears.blocks.native import address as _addr
from flowears.blocks.noise.mcra import power_spectra
from flowears.params import Param
from flowears.ports import In, Out, Power, Spectra, Weights

EPS = np.float32(1e-20)
TINY = np.float32(1e-12)


class SnrWeighting:
    """The recursion of eqs 1 to 4 on power spectra of any per-frame shape.

    Parameters
    ----------
    shape : tuple of int
        Per-frame shape, e.g. ``(M, K)``.
    alpha_d : float
        Weight of the current frame in the a-priori SNR (eq 3).
    gamma : float
        Reverberation decay per frame (eq 2).
    delta : float
        Level of reverberation (eq 2 divides by it).
    posterior : {"subtract", "paper"}
        What eq 3 takes of the current frame (module docstring).
    """

    def __init__(self, shape: tuple[int, ...], alpha_d: float = 0.1, gamma: float = 0.3, delta: float = 1.0,
                 posterior: str = "subtract") -> None:
        if posterior not in ("subtract", "paper"):
            raise ValueError(f"posterior must be 'subtract' or 'paper', got {posterior!r}")
        self.shape = tuple(shape)
        self.alpha_d, self.gamma, self.delta = float(alpha_d), float(gamma), float(delta)
        self.subtract = posterior == "subtract"
        self.reset()

    def reset(self) -> None:
        """Eq 1: zero reverberation, zero previous weighted power."""
        self.reverb = np.zeros(self.shape, dtype=np.float32)
        self.prev = np.zeros(self.shape, dtype=np.float32)      # |zeta X|^2 of the previous frame
        self._state: np.ndarray | None = None    # (2,) + shape: the one-frame kernel's reverb and prev (views)

    def process(self, power: np.ndarray, noise: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Weights of each frame.

        Parameters
        ----------
        power : numpy.ndarray
            ``(T,) + shape`` ``|X|^2``.
        noise : numpy.ndarray
            ``(T,) + shape`` stationary noise ``lambda_s``, same units.
        out : numpy.ndarray, optional
            ``(T,) + shape`` float32 array for the weights (any memory layout); default a new one.

        Returns
        -------
        numpy.ndarray
            ``(T,) + shape`` float32 zeta in [0, 1).
        """
        x2 = np.asarray(power, dtype=np.float32)
        lam_s = np.asarray(noise, dtype=np.float32)
        out = np.empty_like(x2) if out is None else out
        t = x2.shape[0]
        if t == 0:
            return out
        g, a = np.float32(self.gamma), np.float32(self.alpha_d)
        # (1 - gamma) / delta and 1 - alpha_d, both applied to the previous |zeta X|^2 in one call
        coef = np.array([(1 - self.gamma) / self.delta, 1 - self.alpha_d], np.float32)
        if t == 1 and self._frame_compiled(x2[0], lam_s[0], out[0], g, coef, a):
            return out
        coef = coef.reshape((2,) + (1,) * len(self.shape))
        # The same float32 operations as eqs 2-4 written out frame by frame, into buffers made once per call.
        rev, prev = self.reverb.copy(), self.prev.copy()
        den, post = (np.empty(self.shape, np.float32) for _ in range(2))
        scaled = np.empty((2,) + self.shape, np.float32)
        keep = np.empty(self.shape, bool)
        paper = None if self.subtract else np.multiply(x2, a)       # a |X|^2: no recursion in it
        for i in range(t):
            np.multiply(prev, coef, out=scaled)
            rev *= g                                                # eq 2: gamma rev + (1 - gamma) / delta prev
            rev += scaled[0]
            np.add(rev, lam_s[i], out=den)
            if paper is None:
                np.subtract(x2[i], den, out=post)
                np.maximum(post, 0, out=post)
                post *= a
            else:
                post[...] = paper[i]
            num = np.add(scaled[1], post, out=post)                 # eq 3's numerator: (1 - a) prev + a P
            # zeta = xi / (xi + 1) with xi = num / den
            den += num
            den += EPS
            zeta = np.divide(num, den, out=out[i])
            # no subnormal numbers in the recursion (they are very slow): zeta < TINY becomes 0, as
            # zeta * (zeta >= TINY), the same bits since zeta >= 0 for powers and noise >= 0 (NaN stays NaN)
            np.multiply(zeta, np.greater_equal(zeta, TINY, out=keep), out=zeta)
            np.multiply(zeta, zeta, out=prev)
            prev *= x2[i]
        self.reverb, self.prev = rev, prev
        return out


    def _frame_compiled(self, x2: np.ndarray, lam_s: np.ndarray, out: np.ndarray, g: np.float32,
                        coef: np.ndarray, a: np.float32) -> bool:
        """One frame through ``_noise.c`` (the same operations, the same bits), into ``out``; False when the
        library is not available (or ``out`` is not contiguous)."""
        lib = native.library()
        if lib is None or not out.flags.c_contiguous:
            return False
        st = self._state
        if st is None:
            st = self._state = np.empty((2,) + self.shape, np.float32)
        if self.reverb.base is not st or self.prev.base is not st:
            st[0], st[1] = self.reverb, self.prev
            self.reverb, self.prev = st
        consts = np.array([g, coef[0], coef[1], a, EPS, TINY], np.float32)
        x2 = np.ascontiguousarray(x2, dtype=np.float32)
        lam_s = np.ascontiguousarray(lam_s, dtype=np.float32)
        native.check(lib.flowears_snr_weight_frame(_addr(x2), _addr(lam_s), x2.size, _addr(st), _addr(consts),
                                                   int(self.subtract), _addr(out)))
        return True


class SnrWeight(Block):
    """A-priori SNR weighting zeta of every bin (paper eqs 1 to 4), with a reverberation estimate."""

    cost = 0.9  # relative CPU per frame, for flowears.stages

    noise = In(Power("M", "K"), doc="stationary noise lambda_s (from noise.Mcra)")
    spectra = In(Spectra("M", "K"), doc="STFT frames")
    weights = Out(Weights("M", "K"), doc="zeta in [0, 1] per microphone and bin")
    alpha_d = Param(float, default=0.1, gt=0, le=1, tunable=True, doc="adaptation rate of the a-priori SNR (eq 3)")
    gamma = Param(float, default=0.3, ge=0, lt=1, tunable=True, doc="reverberation decay per frame (eq 2)")
    delta = Param(float, default=1.0, gt=0, tunable=True, doc="level of reverberation (eq 2)")
    posterior = Param(str, default="subtract", choices=("subtract", "paper"),
                      doc="eq 3's current term: |X|^2 minus noise and reverberation (C library), or |X|^2")

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        self._w = SnrWeighting((ctx.sizes["M"], ctx.sizes["K"]), self.alpha_d, self.gamma, self.delta,
                               self.posterior)
        self._power = np.empty((0,) + self._w.shape, np.float32)

    def retuned(self, changed: dict) -> None:
        self._w.alpha_d, self._w.gamma, self._w.delta = float(self.alpha_d), float(self.gamma), float(self.delta)

    def reset(self) -> None:
        self._w.reset()

    def process(self, noise: np.ndarray, spectra: np.ndarray) -> dict[str, np.ndarray]:
        t = spectra.shape[0]
        if self._power.shape[0] < t:
            self._power = np.empty((t,) + self._w.shape, np.float32)
        # the weighting keeps no reference to the power it is given: one buffer serves every call
        power = power_spectra(spectra, out=self._power[:t])
        # the weights in the memory layout of the spectra (Stft's: a (T, M, K) view of (M, T, K)), as they
        # always came out, which is what the localizer reading both is fastest with
        out = np.empty_like(spectra, dtype=np.float32)
        return {"weights": self._w.process(power, noise, out=out)}


__all__ = ["SnrWeight", "SnrWeighting"]
