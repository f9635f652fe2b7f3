"""Broadband MUSIC (SEVD, GEVD or GSVD) on the same grid, steering, search and ports as SrpPhat.

Per frame and per sub-band (``bins`` contiguous sub-bands of the band, each one matrix averaged over its bins):

1. the weighted, whitened snapshot ``y = zeta X / |X|`` updates the spatial correlation
   ``R = a R' + (1 - a) y y^H`` (``a`` from the time constant ``smoothing``, as SrpPhat averages its
   cross-spectra);
2. the signal subspace is spanned by the ``signals`` leading vectors of a basis of the chosen method
   (:mod:`.subspace`): the eigenvectors of ``R`` (SEVD), of ``R`` whitened by the noise correlation ``K``
   (GEVD), or the left singular vectors of ``K^-1 R`` (GSVD); ``K`` is averaged over the frames and bins
   without speech (:class:`.subspace.NoiseCorrelation`);
3. the search maximizes the energy of the steering vectors in the subspace summed over the bins,
   ``sum_k a_k(u)^H F_k a_k(u)``: a steered response over pairs, searched exactly as SrpPhat searches its
   cross-spectra (:func:`srp_phat.correlations`, :func:`srp_phat.search`: coarse-to-fine branch and
   bound over the icosphere, Newton refinement off the grid, plane or near-field steering); each bin
   weighs the square root of its largest eigenvalue (the broadband weighting of Nakamura et al.);
4. the source found is deflated out of the subspace (its steering vector's component) and the next
   strongest basis vector joins it, so every search looks at ``signals`` dimensions not yet explained; Q
   searches.

``energy`` is the steered weighted coherence of ``R`` at each direction (mean over pairs and bins of
``Re(R_ij e^{j w tau_ij})``): SrpPhat's scale, so E_T and eq 6 apply unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from flowears.block import BlockError, RunContext
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Weights

from .base import Localizer
from .checks import array_for_run
from .groups import Detection, DiffuseField, SearchGrid
from .planar import fold_to_side, planar_normal
from .srp_phat import (
    SrpTables,
    _lag_positions,
    _sample_cubic,
    correlations,
    make_tables,
    probabilities,
    search,
    weighted_phat,
)
from .subspace import (
    METHODS,
    Correlations,
    NoiseCorrelation,
    bases,
    deflate,
    factor,
    form_pairs,
    noise_transform,
    outer_products,
)


def sub_bands(tables: SrpTables, count: int) -> tuple[SrpTables, np.ndarray]:
    """Split the band of ``tables`` into at most ``count`` contiguous sub-bands of (almost) equal width.

    Each sub-band gets one correlation matrix, the average of its bins' (frequency smoothing: as many
    snapshots as bins in it, at the cost of one eigendecomposition), steered at its mean frequency.

    Returns
    -------
    tables : SrpTables
        ``omega`` the sub-bands' mean angular frequencies, ``bins`` the bin nearest each, ``transform`` rebuilt
        for them (normalised by their count); the lag grid is the band's.
    starts : numpy.ndarray
        ``(Kb,)`` index of each sub-band's first bin in the band.
    """
    kb = tables.bins.size
    groups = np.array_split(np.arange(kb), min(count, kb))
    starts = np.array([g[0] for g in groups])
    omega = np.array([tables.omega[g].mean() for g in groups])
    tau = tables.lag0 + tables.lag_step * np.arange(tables.lags)
    ph = np.outer(omega, tau)
    p = tables.pairs.shape[0]
    transform = (np.concatenate([np.cos(ph), -np.sin(ph)]) / (omega.size * p)).astype(np.float32)
    centre = tables.bins[[g[g.size // 2] for g in groups]]
    return dataclasses.replace(tables, bins=centre, omega=omega, transform=transform), starts


def pair_parts(f: np.ndarray, tables: SrpTables) -> tuple[np.ndarray, np.ndarray]:
    """The pairs ``(i < j)`` of ``(T, Kb, M, M)`` matrices as :func:`srp_phat.correlations` takes cross-spectra:
    real and imaginary parts, each ``(P, T, Kb)`` float32."""
    sel = f[:, :, tables.pairs[:, 0], tables.pairs[:, 1]].transpose(2, 0, 1)        # (P, T, Kb)
    return (np.ascontiguousarray(sel.real, dtype=np.float32), np.ascontiguousarray(sel.imag, dtype=np.float32))


def steering(u: np.ndarray, tables: SrpTables) -> tuple[np.ndarray, np.ndarray]:
    """Steering vectors ``exp(j w a_m(u))`` of directions ``u`` (``(T, 3)``; plane or near-field, as SrpPhat):
    real and imaginary parts ``(M, T, Kb)`` float32."""
    ph = (tables.mic_advances(u).T[:, :, None] * tables.omega[None, None, :]).astype(np.float32)
    return np.cos(ph), np.sin(ph)


REFRESH = 8  # frames of the stream between two factorizations of the noise correlation


class MusicState:
    """The tables, the correlation matrices and the noise correlation of one MUSIC localizer.

    Parameters
    ----------
    tables : SrpTables
        From :func:`srp_phat.make_tables`: the band, array, grid and steering.
    method : {"sevd", "gevd", "gsvd"}
    signals : int
        Dimension of the signal subspace, 1 to M - 1.
    alpha : float
        Forgetting factor of ``R`` per frame.
    noise_alpha : float
        Forgetting factor of ``K`` per noise-only frame.
    noise_threshold : float
        Mean SNR weight below which a bin of a frame counts as noise only.
    bins : int
        Sub-bands of the band (:func:`sub_bands`), each one correlation matrix.

    Notes
    -----
    ``K`` is updated every frame, but factorized (:func:`subspace.noise_transform`) only every ``REFRESH``
    frames of the stream (counted from its start, so the result does not depend on the batches): it moves
    with a time constant of about a second, and its Cholesky factor and inverse cost as much as the
    eigendecomposition of ``R``.
    """

    def __init__(self, tables: SrpTables, method: str = "sevd", signals: int = 2, alpha: float = 0.9,
                 noise_alpha: float = 0.99, noise_threshold: float = 0.1, bins: int = 24) -> None:
        self.band = tables.bins
        tables, self.starts = sub_bands(tables, bins)
        self.sizes = np.diff(np.append(self.starts, self.band.size)).astype(np.float32)[None, :, None, None]
        m, kb = tables.mics, tables.bins.size
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        if not 1 <= signals < m:
            raise ValueError(f"signals must be between 1 and M - 1 = {m - 1}, got {signals}")
        self.tables, self.method, self.signals = tables, method, int(signals)
        self.correlation = Correlations(kb, m, alpha)
        self.noise = NoiseCorrelation(kb, m, noise_alpha, noise_threshold) if method != "sevd" else None
        self.reset()

    def reset(self) -> None:
        self.correlation.reset()
        if self.noise is not None:
            self.noise.reset()
        self.frames = 0
        m = self.tables.mics
        self.transform = np.broadcast_to(np.eye(m, dtype=np.complex128), (self.tables.bins.size, m, m))

    def _averages(self, y: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The snapshots' outer products averaged over each sub-band's bins: real, imaginary ``(T, Kb, M, M)``."""
        return tuple(np.add.reduceat(part, self.starts, axis=1) / self.sizes for part in outer_products(*y))

    def _transforms(self, k: np.ndarray) -> np.ndarray:
        """Each frame's noise transform ``(T, Kb, M, M)``: that of the last refresh frame at or before it."""
        t = k.shape[0]
        fresh = (self.frames + np.arange(t)) % REFRESH == 0
        table = np.concatenate([self.transform[None], noise_transform(k[fresh], self.method)])
        out = table[np.cumsum(fresh)]
        self.transform = table[-1]
        return out

    def subspaces(self, spectra: np.ndarray, weights: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        """Update the matrices with a batch ``(T, M, K)``; each frame's ``R``, basis and steering whitening
        (``(T, Kb, M, M)`` each; the whitening ``None`` but for GEVD) and each bin's largest eigenvalue
        (singular value for GSVD; ``(T, Kb)``)."""
        r = self.correlation.process(*self._averages(weighted_phat(spectra, weights, self.band)))
        noise = None
        if self.noise is not None:
            mean = None
            if weights is not None:       # the mean weight of each sub-band over its bins and the microphones
                w = np.asarray(weights)[..., self.band].astype(np.float32).mean(axis=1)     # (T, K band)
                mean = np.add.reduceat(w, self.starts, axis=1) / self.sizes[0, :, 0, 0]
            unit = self._averages(weighted_phat(spectra, None, self.band))
            noise = self._transforms(self.noise.process(*unit, mean))
        self.frames += spectra.shape[0]
        e, strongest = bases(r, noise, self.method)
        return r, e, noise if self.method == "gevd" else None, strongest


def music(spectra: np.ndarray, weights: np.ndarray | None, state: MusicState,
          detection: Detection = Detection(), grid: SearchGrid = SearchGrid()) -> np.ndarray:
    """Q potential sources per frame by broadband MUSIC.

    Parameters
    ----------
    spectra : numpy.ndarray
        ``(T, M, K)`` complex STFT frames.
    weights : numpy.ndarray or None
        ``(T, M, K)`` SNR weights zeta in [0, 1], or ``None`` (all 1; GEVD and GSVD then keep ``K = I``).
    state : MusicState
        Its matrices carry over from call to call.
    detection, grid
        As :func:`srp_phat.srp_phat`: how many sources, eq 6, and how each search goes.

    Returns
    -------
    numpy.ndarray
        ``(T, Q, 5)`` float32: x, y, z, energy, probability.
    """
    count, e_t, later = detection.count, detection.e_t, tuple(detection.probabilities)
    candidates, max_cells, exhaustive, refine = grid.candidates, grid.max_cells, grid.exhaustive, grid.refine
    tables = state.tables
    spectra = np.asarray(spectra)
    if spectra.ndim != 3 or spectra.shape[1] != tables.mics:
        raise ValueError(f"spectra must be (T, {tables.mics}, K), got {spectra.shape}")
    t = spectra.shape[0]
    out = np.zeros((t, count, 5), dtype=np.float32)
    if t == 0:
        return out
    r, e, w, strongest = state.subspaces(spectra, weights)
    coherence = correlations(*pair_parts(r, tables), tables)               # R's steered response: the energy
    d, top = state.signals, tables.mics - 1
    # each sub-band weighted by the square root of its largest eigenvalue (Nakamura et al.'s broadband MUSIC):
    # the subspace alone ignores power, and this brings back how much of the sub-band the SNR weights kept
    g_all = factor(e[..., :min(d + count - 1, top)], w, np.sqrt(strongest))  # (D', M, T, Kb) each
    gr, gi = g_all[0][:d], g_all[1][:d]
    for q in range(count):
        rq = correlations(*form_pairs(gr, gi, tables.pairs), tables)
        u, _ = search(rq, tables, candidates, max_cells, exhaustive, refine)
        out[:, q, :3] = u
        out[:, q, 3] = _sample_cubic(coherence, _lag_positions(u[:, None, :], tables))[:, 0]
        if q + 1 < count:
            gr, gi = deflate(gr, gi, *steering(u, tables))
            if d + q < top:   # the next strongest basis vector joins: `signals` dimensions not yet explained
                gr = np.concatenate([gr, g_all[0][d + q:d + q + 1]])
                gi = np.concatenate([gi, g_all[1][d + q:d + q + 1]])
    out[:, :, 4] = probabilities(out[:, :, 3], e_t, later)
    return out


class Music(Localizer):
    """Potential sources by broadband MUSIC (SEVD, GEVD or GSVD) over an icosphere grid; a drop-in for
    ``loc.SrpPhat`` (same ports, energy scale, band, grid, near-field steering and search)."""

    cost = 10.0  # relative CPU per frame (flowears.stages; SrpPhat 6.3): measured 1.4-1.6 times SrpPhat's

    weights = In(Weights("M", "K"), optional=True,
                 doc="SNR weights zeta (noise.SnrWeight); they also tell GEVD/GSVD where the noise is alone. "
                     "None: all 1")
    method = Param(str, default="sevd", choices=METHODS,
                   doc="subspace: eigenvectors of R (sevd), of R whitened by the noise correlation K (gevd), "
                       "or left singular vectors of K^-1 R (gsvd; HARK)")
    bins = Param(int, default=24, ge=1, doc="sub-bands of the band, each one correlation matrix averaged over "
                                             "its bins (an eigendecomposition per sub-band and frame)")
    signals = Param(int, default=2, ge=1, doc="dimension of the signal subspace (sources expected at once; "
                                               "at most M - 1)")
    diffuse_field = Uses(DiffuseField, ignored={
        "diffuse": "MUSIC keeps diffuse sound out of its signal subspace (the noise subspace spans it; gevd and "
                   "gsvd whiten by the noise's own covariance); the removal works on SRP-PHAT's pair cross-spectra"})
    smoothing = Param(float, default=0.03, gt=0, unit="s",
                      doc="time constant of the correlation matrices R (SrpPhat's average of the cross-spectra)")
    noise_window = Param(float, default=1.0, gt=0, unit="s",
                         doc="gevd, gsvd: time constant of the noise correlation K over noise-only frames")
    noise_threshold = Param(float, default=0.1, gt=0, le=1,
                            doc="gevd, gsvd: a bin of a frame is noise only where its mean SNR weight is below "
                                "this (noise.SnrWeight gives stationary noise about 0.04)")

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        meta = ctx.meta
        arr = array_for_run(self, ctx)
        rate = meta.frame_rate or (meta.sample_rate / (meta.frame_length // 2))
        try:
            tables = make_tables(arr.positions, meta.sample_rate, meta.frame_length, self.band, self.grid,
                                 self.near_field, self.speed_of_sound)
            self._state = MusicState(tables, self.method, min(self.signals, arr.count - 1),
                                     float(np.exp(-1.0 / (self.smoothing * rate))),
                                     float(np.exp(-1.0 / (self.noise_window * rate))), self.noise_threshold,
                                     self.bins)
        except ValueError as exc:
            raise BlockError(f"{self.type_name}: {exc}") from None
        self._normal = planar_normal(arr.positions)

    def reset(self) -> None:
        self._state.reset()

    def process(self, spectra: np.ndarray, weights: np.ndarray | None = None) -> dict[str, np.ndarray]:
        out = music(spectra, weights, self._state, self.detection, self.grid)
        return {"potentials": fold_to_side(out, self._normal)}


__all__ = ["Music", "MusicState", "music", "sub_bands", "pair_parts", "steering"]
