"""Broadband MUSIC (standard eigenvalue decomposition, SEVD-MUSIC) on the same grid and ports as SrpPhat.

Per frame and bin of the band (a subset of ``bins`` bins spread over it):

1. the whitened, weighted snapshot ``y = zeta X / |X|`` updates a recursive spatial correlation
   ``R = a R + (1 - a) y y^H`` (``a`` from a time constant, so it carries over to other hops);
2. the ``signals`` leading eigenvectors of ``R`` span the signal subspace ``E_s``;
3. the narrowband MUSIC cost ``c_k(u) = 1 - |E_s^H a_k(u)|^2 / M`` (the share of the steering vector
   ``a_k(u)`` outside the signal subspace) is averaged over the bins, and the pseudo-spectrum is
   ``1 / mean_k c_k(u)``.

Potential sources are the Q highest local maxima of the pseudo-spectrum over the grid, each refined off
the grid.  Their ``energy`` is the steered weighted coherence of ``R`` at that direction, the same scale as
:mod:`srp_phat`'s (mean over pairs and bins), so E_T and eq 6 apply unchanged.
"""

from __future__ import annotations

import numpy as np

from flowears.arrays import SPEED_OF_SOUND, MicArray
from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.params import Param
from flowears.ports import In, Out, Potentials, Spectra, Weights

from .checks import band_problems, check_band, check_geometry, own_array_size
from .grid import dot3, icosphere, refine_on_sphere
from .planar import fold_to_side, planar_normal
from .srp_phat import array_for_run, band_bins, check_stream, probabilities, stream_array


class MusicState:
    """Recursive spatial correlation matrices and the MUSIC search of one array and band.

    Parameters
    ----------
    positions : numpy.ndarray
        ``(M, 3)`` microphone positions, metres.
    sample_rate : float
        Hz.
    frame_length : int
        FFT size N.
    f_low, f_high : float
        Band, Hz.
    bins : int
        Most bins used, spread evenly over the band.
    level : int
        Icosphere subdivisions of the grid.
    signals : int
        Dimension of the signal subspace (sources expected at once), less than M.
    alpha : float
        Forgetting factor of the correlation matrices per frame.
    speed_of_sound : float
        m/s.
    """

    def __init__(self, positions: np.ndarray, sample_rate: float, frame_length: int, f_low: float = 100.0,
                 f_high: float = 4000.0, bins: int = 32, level: int = 4, signals: int = 2, alpha: float = 0.9,
                 speed_of_sound: float = SPEED_OF_SOUND) -> None:
        pos = np.asarray(positions, dtype=np.float64)
        self.m = pos.shape[0]
        if not 1 <= signals < self.m:
            raise ValueError(f"signals must be between 1 and M - 1 = {self.m - 1}, got {signals}")
        band = band_bins(sample_rate, frame_length, f_low, f_high)
        if band.size > bins:
            band = band[np.unique(np.round(np.linspace(0, band.size - 1, bins)).astype(int))]
        self.bins = band
        self.omega = 2 * np.pi * band * sample_rate / frame_length
        self.scaled = pos / speed_of_sound
        self.grid = icosphere(level)
        self.signals, self.alpha = int(signals), float(alpha)
        self.steer = self.steering(self.grid.points)                      # (Kb, M, G)
        self.reset()

    def reset(self) -> None:
        kb = self.bins.size
        self.r = np.zeros((kb, self.m, self.m), dtype=np.complex64)
        self.frames = 0

    def steering(self, u: np.ndarray) -> np.ndarray:
        """``(Kb, M, n)`` steering vectors ``exp(j w u.p / c)`` of unit vectors ``u`` ``(n, 3)``."""
        ph = self.omega[:, None, None] * dot3(u, self.scaled).T[None]           # (Kb, M, n)
        return np.exp(1j * ph).astype(np.complex64)

    def update(self, y: np.ndarray) -> None:
        """Add one snapshot ``(M, Kb)`` to the correlation matrices."""
        yk = y.T                                                                  # (Kb, M)
        outer = yk[:, :, None] * np.conj(yk[:, None, :])
        a = np.float32(self.alpha if self.frames else 0.0)
        self.r = a * self.r + (1 - a) * outer
        self.frames += 1

    def cost(self, es: np.ndarray, steer: np.ndarray) -> np.ndarray:
        """Mean over bins of ``1 - |E_s^H a|^2 / M`` for steering vectors ``(Kb, M, n)``: ``(n,)``."""
        proj = np.matmul(np.conj(np.swapaxes(es, 1, 2)), steer)                 # (Kb, D, n)
        inside = (proj.real ** 2 + proj.imag ** 2).sum(axis=1) / self.m
        return np.maximum(1.0 - inside.mean(axis=0), 1e-6)

    def coherence(self, steer: np.ndarray) -> np.ndarray:
        """Steered weighted coherence of ``R`` (mean over pairs and bins) for ``(Kb, M, n)``: ``(n,)``."""
        ra = np.matmul(self.r, steer)                                             # (Kb, M, n)
        quad = np.real(np.sum(np.conj(steer) * ra, axis=1))                       # a^H R a
        diag = np.real(np.trace(self.r, axis1=1, axis2=2))[:, None]
        return ((quad - diag) / (self.m * (self.m - 1))).mean(axis=0)

    def peaks(self, count: int) -> np.ndarray:
        """The ``count`` best potential sources of the current matrices: ``(count, 4)`` x, y, z, energy."""
        _, vec = np.linalg.eigh(self.r)
        es = vec[:, :, self.m - self.signals:]                                   # leading eigenvectors
        spec = 1.0 / self.cost(es, self.steer)                                    # (G,)
        nb = self.grid.neighbours
        local = np.flatnonzero(np.all(spec[:, None] >= spec[nb], axis=1))
        order = local[np.argsort(-spec[local], kind="stable")]
        if order.size < count:  # fewer maxima than wanted: fill with the best other points
            rest = np.setdiff1d(np.argsort(-spec, kind="stable"), order, assume_unique=True)
            order = np.concatenate([order, rest[:count - order.size]])
        start = self.grid.points[order[:count]]

        def evaluate(pts: np.ndarray) -> np.ndarray:
            flat = pts.reshape(-1, 3)
            return (1.0 / self.cost(es, self.steering(flat))).reshape(pts.shape[:-1])

        u, _ = refine_on_sphere(evaluate, start, self.grid.spacing / 2, steps=3)
        out = np.empty((count, 4))
        out[:, :3] = u
        out[:, 3] = self.coherence(self.steering(u))
        return out


class Music(Block):
    """Potential sources by broadband SEVD-MUSIC over an icosphere grid; a drop-in for ``loc.SrpPhat``."""

    cost = 20.0  # relative CPU per frame (flowears.stages): an eigendecomposition per frequency bin

    spectra = In(Spectra("M", "K"), doc="STFT frames")
    weights = In(Weights("M", "K"), optional=True, doc="SNR weights zeta (noise.SnrWeight); none: all 1")
    potentials = Out(Potentials("Q"), doc="x, y, z (unit vector), energy, probability")
    array = Param(MicArray, default=None, doc="microphone geometry; default: the array carried by the stream")
    count = Param(int, default=4, ge=1, le=16, bind="Q", doc="potential sources per frame (Q)")
    e_t = Param(float, default=0.07, gt=0, doc="energy threshold of eq 6, same scale as loc.SrpPhat")
    probabilities = Param(list[float], default=[0.3, 0.16, 0.03], ge=0, le=1,
                          doc="eq 6 probabilities of q = 1, 2, 3...; later ones 0.01")
    f_low = Param(float, default=100.0, ge=0, unit="Hz", doc="lowest frequency used")
    f_high = Param(float, default=4000.0, gt=0, unit="Hz", doc="highest frequency used (clipped to Nyquist)")
    bins = Param(int, default=32, ge=1, doc="most frequency bins used, spread over the band")
    level = Param(int, default=4, ge=0, le=6, doc="icosphere subdivisions of the grid (4: 2562 points)")
    signals = Param(int, default=2, ge=1, doc="dimension of the signal subspace (sources expected at once)")
    window = Param(float, default=0.1, gt=0, unit="s", doc="time constant of the correlation matrices")
    speed_of_sound = Param(float, default=SPEED_OF_SOUND, gt=0, unit="m/s", doc="speed of sound")

    def check_params(self) -> list[tuple[str, str]]:
        return band_problems(self)

    def derive(self, meta: StreamMeta) -> StreamMeta:
        check_stream(self, meta)
        check_geometry(self, stream_array(self, meta), meta)
        check_band(self, meta)
        return meta

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return own_array_size(self)

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        meta = ctx.meta
        arr = array_for_run(self, ctx)
        rate = meta.frame_rate or (meta.sample_rate / (meta.frame_length // 2))
        alpha = float(np.exp(-1.0 / (self.window * rate)))
        try:
            self._state = MusicState(arr.positions, meta.sample_rate, meta.frame_length, self.f_low, self.f_high,
                                     self.bins, self.level, min(self.signals, arr.count - 1), alpha,
                                     self.speed_of_sound)
        except ValueError as exc:
            raise BlockError(f"{self.type_name}: {exc}") from None
        self._later = tuple(self.probabilities)
        self._normal = planar_normal(arr.positions)

    def reset(self) -> None:
        self._state.reset()

    def process(self, spectra: np.ndarray, weights: np.ndarray | None = None) -> dict[str, np.ndarray]:
        st = self._state
        x = np.asarray(spectra)[..., st.bins].astype(np.complex64)
        w = None if weights is None else np.asarray(weights, dtype=np.float32)[..., st.bins]
        t = x.shape[0]
        out = np.zeros((t, self.count, 5), dtype=np.float32)
        for i in range(t):   # frame by frame: the matrices are a recursion (and shapes never depend on T)
            scale = 1.0 / (np.abs(x[i]) + np.float32(1e-20))
            if w is not None:
                scale = scale * w[i]
            st.update(x[i] * scale.astype(np.complex64))
            out[i, :, :4] = st.peaks(self.count)
        if t:
            out[:, :, 4] = probabilities(out[:, :, 3], self.e_t, self._later)
        return {"potentials": fold_to_side(out, self._normal)}


__all__ = ["Music", "MusicState"]
