"""MVDR / LCMV beamforming of the tracked sources, with an interference-and-noise covariance per source.

For source ``s`` in bin ``k`` the weights minimise the output power of the interference and noise,
``w^H R_s w``, subject to one constraint per tracked source (Frost 1972; Van Trees, *Optimum Array
Processing*, 6.7): unit response towards ``s``, zero towards every other tracked source,

    w_s = R_s^-1 A (A^H R_s^-1 A)^-1 e_s,          A = [a_1 ... a_S'] (M x S', the steering vectors).

With one source this is MVDR, ``R_s^-1 a / (a^H R_s^-1 a)``. The constraints take out the other
sources' direct paths whatever ``R_s`` holds; ``R_s`` is what removes the rest: their reflections and
reverberation, the diffuse background, the fan.

The noise model: ``R_s`` is the spatial correlation of the microphone spectra over the frames where
source ``s`` is inactive, weighted by the tracker's activity ``P(A|O)`` of its track (the tracks' last
field, eqs 20-22):

    R_s <- R_s + (1 - alpha)(1 - activity_s)(X X^H - R_s).

Leaving the source out of its own covariance keeps the beamformer from cancelling it. The source never
sits exactly on ``a_s`` (reverberation, geometry errors, the nominal distance), and what of it is off
the constraint, its early reflections above all (coherent with the direct path), is taken for
interference by a covariance that holds it: on the static scene, weighting each bin by how little of
its power the source's own output carried (a per-bin mask) still let enough in to lose 5 dB of SIR and
0.14 of STOI against this (docs/blocks/separation.md). ``noise.Mcra``'s per-microphone noise power is
not used: it is a diagonal ``R`` (levels, no spatial coherence), with which LCMV is a weighted
pseudo-inverse of ``A``, i.e. GSS's geometric starting point, blind to the reverberation that is most
of what is left after the nulls (measured as ``loading`` -> large).

Robustness: diagonal loading ``R_s + loading tr(R_s)/M I`` bounds the white-noise gain and the
cancellation of a mismatched source; ``A^H R_s^-1 A`` gets a relative floor ``_GRAM_FLOOR`` so that two
directions that coincide (the DC bin, crossing tracks, grating lobes) share a response instead of
asking for infinite gain. A new slot starts from ``R_s`` = the running microphone power times ``I``:
the regularised pseudo-inverse, separating from its first frame as GSS's ``init: pinv`` does.

Cost: ``R_s^-1`` is recomputed every ``update`` frames (counted from the start, so any batching gives the
same frames); the constraints are solved every frame with the current tracks, batched over bins.
"""

from __future__ import annotations

import math

import numpy as np

from flowears.block import RunContext
from flowears.blocks.sep.base import Separator
from flowears.blocks.sep.steering import (
    Steering,
    slot_changes,
    slot_runs,
)
from flowears.params import Param

_POWER_FLOOR = np.float32(1e-15)   # floor of the microphone power (as sep.Gss): silent bins stay finite
_GRAM_FLOOR = 1e-3                 # relative floor of A^H R^-1 A's diagonal: coinciding directions stay bounded
_CHUNK = 8                         # frames whose steering vectors are computed at once


def solve_small(g: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``g x = b`` for many small Hermitian positive-definite systems at once.

    Gaussian elimination without pivoting (stable for such matrices), vectorised over the leading
    axes: for the ``S' x S'`` constraint systems of every bin, a few numpy calls instead of one LAPACK
    call per bin.

    Parameters
    ----------
    g : numpy.ndarray
        ``(..., n, n)`` matrices (overwritten).
    b : numpy.ndarray
        ``(..., n)`` right-hand sides (overwritten).

    Returns
    -------
    numpy.ndarray
        ``(..., n)`` solutions.
    """
    n = g.shape[-1]
    for i in range(n - 1):
        f = g[..., i + 1:, i] / g[..., i, i, None]                        # (..., n-i-1)
        g[..., i + 1:, i:] -= f[..., :, None] * g[..., i, None, i:]
        b[..., i + 1:] -= f * b[..., i, None]
    x = np.empty_like(b)
    for i in range(n - 1, -1, -1):
        rest = np.sum(g[..., i, i + 1:] * x[..., i + 1:], axis=-1) if i < n - 1 else 0
        x[..., i] = (b[..., i] - rest) / g[..., i, i]
    return x


def lcmv_weights(p: np.ndarray, a: np.ndarray) -> np.ndarray:
    """LCMV weights of each source from its inverse covariance and the steering vectors of all.

    Parameters
    ----------
    p : numpy.ndarray
        ``(S', K, M, M)`` inverse of each source's (loaded) interference-and-noise covariance.
    a : numpy.ndarray
        ``(K, M, S')`` steering vectors of the S' tracked sources, per bin.

    Returns
    -------
    numpy.ndarray
        ``(S', K, M)`` complex64 weights ``w_s``: ``w_s^H a_s = 1`` and ``w_s^H a_r = 0`` (``r != s``), up to the
        floor on ``A^H R^-1 A``.
    """
    n = a.shape[-1]
    pa = np.matmul(p, a)                                                  # (S', K, M, S') = R_s^-1 A
    gram = np.matmul(np.conj(np.swapaxes(a, -1, -2)), pa)                 # (S', K, S', S') = A^H R_s^-1 A
    diag = gram.reshape(*gram.shape[:-2], n * n)[..., :: n + 1]           # a view of the diagonals
    diag += np.float32(_GRAM_FLOOR) * diag.real.mean(axis=-1, keepdims=True)
    e = np.zeros(gram.shape[:-1], gram.dtype)                              # (S', K, S'): e_s for source s
    e[np.arange(n), :, np.arange(n)] = 1
    g = solve_small(gram, e)                                              # (A^H R_s^-1 A)^-1 e_s
    return np.matmul(pa, g[..., None])[..., 0]


class Lcmv:
    """Recursive LCMV separation over track slots, batched over frequency bins.

    Parameters
    ----------
    steering : Steering
        Steering model of the array (sets M and K).
    slots : int
        Number of track slots S.
    alpha : float
        Per-frame forgetting factor of each source's covariance (in frames where its track is inactive).
    loading : float
        Diagonal loading, relative to the mean eigenvalue ``tr(R)/M``.
    update : int
        Frames between two inversions of the covariances.
    nyquist : bool
        Whether the last bin is the Nyquist bin (even N): its output is made real.
    """

    def __init__(self, steering: Steering, slots: int, alpha: float = 0.99, loading: float = 0.1,
                 update: int = 16, nyquist: bool = True) -> None:
        self.steering = steering
        self.s, self.m, self.k = slots, steering.m, steering.k
        self.alpha, self.loading, self.update, self.nyquist = np.float32(alpha), loading, update, nyquist
        self.reset()

    def reset(self) -> None:
        """Forget every source and the microphone power."""
        s, k, m = self.s, self.k, self.m
        self.r = np.zeros((s, k, m, m), np.complex64)     # interference-and-noise covariance per slot
        self.p = np.zeros((s, k, m, m), np.complex64)     # inverse of the loaded r, refreshed every `update`
        self.ids = np.full(s, -1, np.int64)
        self.power: np.ndarray | None = None              # running ||X||^2 / M per bin: a new slot's start
        self.frame = 0

    def _inverse(self, r: np.ndarray) -> np.ndarray:
        """Inverse of the loaded covariances ``r`` ``(S', K, M, M)``."""
        trace = np.trace(r, axis1=-2, axis2=-1).real * np.float32(1 / self.m)         # (S', K)
        load = np.float32(self.loading) * trace + _POWER_FLOOR
        return np.linalg.inv(r + load[..., None, None] * np.eye(self.m, dtype=np.float32))

    def _start(self, slots: np.ndarray) -> None:
        """New sources: ``R = P I`` with the running microphone power (the regularised pseudo-inverse)."""
        idx = np.arange(self.m)
        power = np.maximum(self.power, _POWER_FLOOR)
        self.r[slots] = 0
        self.r[slots[:, None], :, idx, idx] = power
        self.p[slots] = 0                                  # the inverse of a loaded P I, without LAPACK
        self.p[slots[:, None], :, idx, idx] = 1 / (power * np.float32(1 + self.loading) + _POWER_FLOOR)

    def _follow_power(self, nx: np.ndarray) -> None:
        if self.power is None:
            self.power = nx.copy()
        else:
            self.power *= self.alpha
            self.power += (1 - self.alpha) * nx

    def process(self, spectra: np.ndarray, tracks: np.ndarray) -> np.ndarray:
        """Frames ``(T, M, K)`` with tracks ``(T, S, 5)``: separated ``(T, S, K)`` complex64.

        The tracks' activity (their last field, in [0, 1]) weighs how much a frame teaches its source's
        covariance. Frame by frame (the covariances recurse); within a run of frames with the same slot ids the
        active slots' covariances stay gathered, and the steering vectors of a few frames are
        computed at once. The result does not depend on how the frames are batched.
        """
        t_total = spectra.shape[0]
        out = np.zeros((t_total, self.s, self.k), np.complex64)
        xs = np.ascontiguousarray(np.swapaxes(np.asarray(spectra, np.complex64), 1, 2))   # (T, K, M)
        nxs = (xs.real * xs.real + xs.imag * xs.imag).sum(axis=2) * np.float32(1 / self.m)   # (T, K)
        ids = np.rint(tracks[:, :, 0]).astype(np.int64)
        one_minus = np.float32(1) - self.alpha
        for t0, t1 in slot_runs(ids):
            new, active = slot_changes(ids[t0], self.ids)
            self.ids = ids[t0]
            act = np.flatnonzero(active)
            if act.size == 0:
                for t in range(t0, t1):
                    self._follow_power(nxs[t])
                self.frame += t1 - t0
                continue
            self._follow_power(nxs[t0])
            if new.any():
                self._start(np.flatnonzero(new))
            r, p = self.r[act], self.p[act]                                 # gathered for the run
            activity = tracks[:, act, 4]
            for c0 in range(t0, t1, _CHUNK):
                c1 = min(c0 + _CHUNK, t1)
                a_all = self.steering.vectors(tracks[c0:c1, act, 1:4].reshape(-1, 3))
                a_all = a_all.reshape(c1 - c0, act.size, self.m, self.k).transpose(0, 3, 2, 1)   # (T', K, M, S')
                for t in range(c0, c1):
                    if t > t0:
                        self._follow_power(nxs[t])
                    x = xs[t]                                               # (K, M)
                    w = lcmv_weights(p, np.ascontiguousarray(a_all[t - c0]))
                    y = np.sum(np.conj(w) * x, axis=-1)                     # (S', K) = w_s^H X
                    out[t, act] = y
                    # R_s learns from the frames where its source is inactive (the tracker's activity)
                    step = (one_minus * (1 - np.clip(activity[t], 0, 1))).astype(np.float32)[:, None, None, None]
                    diff = np.subtract(r, x[:, :, None] * np.conj(x)[:, None, :])   # R_s - X X^H
                    diff *= step
                    r -= diff
                    if self.frame % self.update == 0:
                        p = self._inverse(r)
                    self.frame += 1
            self.r[act], self.p[act] = r, p
        out[:, :, 0] = out[:, :, 0].real                                   # DC and Nyquist are real
        if self.nyquist:
            out[:, :, -1] = out[:, :, -1].real
        return out


class Mvdr(Separator):
    """MVDR/LCMV beamformer per tracked source; same ports and steering lines as ``sep.Gss``.

    Each output keeps a unit response towards its source and nulls towards the other tracked
    sources, and minimises what remains (their reverberation, the diffuse noise) with a spatial
    covariance learnt from the frames where its track is inactive, diagonally loaded. A slot whose id
    changes starts again from the geometry; empty slots output zeros.
    """

    cost = 20.0  # relative CPU per frame (flowears.stages; Gss 3.7): measured 6 times Gss with two sources


    noise_time = Param(float, default=1.0, gt=0, unit="s",
                       doc="time constant of each source's interference-and-noise covariance, counted in "
                           "frames where its track is inactive")
    loading = Param(float, default=0.1, ge=0, le=1000,
                    doc="diagonal loading of the covariance, relative to its mean eigenvalue: bounds the "
                        "white-noise gain and the cancellation of a source off its steering vector "
                        "(large: the regularised pseudo-inverse of the steering vectors)")
    update = Param(int, default=16, ge=1, le=64,
                   doc="frames between two inversions of the covariances (the constraints follow the "
                       "tracks every frame)")

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        steering = self.steering(ctx)
        alpha = math.exp(-meta.hop / (meta.sample_rate * self.noise_time))
        self._lcmv = Lcmv(steering, ctx.sizes["S"], alpha, self.loading, self.update,
                          meta.frame_length % 2 == 0)

    def reset(self) -> None:
        self._lcmv.reset()

    def process(self, spectra: np.ndarray, tracks: np.ndarray) -> dict[str, np.ndarray]:
        return {"separated": self._lcmv.process(spectra, tracks)}
