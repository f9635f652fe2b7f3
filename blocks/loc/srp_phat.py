"""Steered-response power with a weighted phase transform (SRP-PHAT, paper eqs 5 and 6).

How a frame is searched
-----------------------
1. Each microphone's spectrum is whitened and weighted, ``Y = zeta X / |X|`` (eq 5), on the bins of
   a frequency band only.
2. Every pair's cross-spectrum is turned into a cross-correlation on a fine lag grid (a step of
   ``1 / (oversample * f_high)`` seconds, finer for small arrays so that at least 64 lags span the
   delays): interpolated like ODAS's x4 zero padding, but by a direct transform of the band's bins,
   whose cost does not grow with the sample rate.  Optionally each is max-filtered over the delay
   uncertainty of the geometry (ODAS).
3. Coarse stage: each cell of a coarse icosphere (162 points) gets the sum over pairs of the maximum
   of the pair's correlation over the lags its fine points read (a range-maximum query): an upper
   bound of the energy of every fine point of the cell.
4. Fine stage: the fine points (2562) of the cells with the best bounds are evaluated (branch and
   bound, a few cells at a time); the best one is refined
   off the grid by Newton's method on the sphere (trust region; the interpolated correlations are
   differentiated analytically), so the estimate has no plateau or grid bias.
5. The source found is removed from the cross-spectra (CLEAN: the plane wave's share of each bin,
   :func:`remove_source`; or, with ``removal: projection``, the component along its steering vector is
   projected out of the weighted spectra), the correlations are recomputed, and the next of the Q
   searches starts.

The steering is of plane waves, or with ``source_distance`` of spherical waves from that distance from
the microphones' centroid (near-field): the grid's pair delays, the refinement's derivatives and the
removal's steering vectors then all use the travel times from ``centroid + r u`` to each microphone.

Energy scale
------------
``energy`` is the mean, over microphone pairs and over the band's bins, of the steered weighted
coherence ``Re(Y_i Y_j^* e^{j w tau_ij})``: 1 for one noise-free plane wave with all weights 1, about 0
for diffuse noise.  It does not depend on the sample rate, the frame length, the band or the number of
microphones.  ManyEars C summed the same terms over all N two-sided bins and all pairs, after a +-5
sample max filter; on the paper's static scene its energy is a median 8600 times this scale for the
frames with speech, so its ``E_T = 600`` is ``0.07`` here (``benchmarks/bench_localization.py
--calibrate``; ``docs/blocks/localization.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowears.arrays import SPEED_OF_SOUND
from flowears.block import BlockError, ParamProblems, RunContext, StreamMeta
from flowears.blocks.geometry import NearField
from flowears.params import Param

from . import compiled
from .base import Localizer
from .checks import array_for_run
from .diffuse import EPS as DIFFUSE_EPS
from .diffuse import diffuse_coherence, remove_diffuse
from .grid import Hierarchy, dot3, hierarchy, icosphere, tangent_basis
from .groups import DEFAULT_PROBABILITIES, Band, Detection, SearchGrid
from .planar import fold_to_side, planar_normal

EPS = 1e-20
LATER_PROBABILITY = 0.01  # q >= 4 (the reference library's value)
FEW_FRAMES = 4  # frames up to which the coarse bounds are computed frame by frame (the same bits)
GATHER_COLUMNS = 2048  # frames x bins up to which pair products are one gathered operation each
MIN_LAGS = 64  # lags across the delay range at least: interpolation error stays small on small arrays


@dataclass(frozen=True, eq=False)
class SrpTables:
    """Precomputed tables of one array, sample rate, frame length, band and grid.

    Attributes
    ----------
    bins : numpy.ndarray
        ``(Kb,)`` indices of the STFT bins in the band.
    omega : numpy.ndarray
        ``(Kb,)`` their angular frequencies, rad/s.
    pairs : numpy.ndarray
        ``(P, 2)`` microphone indices ``(i, j)``, ``i < j``.
    positions : numpy.ndarray
        ``(M, 3)`` microphone positions divided by the speed of sound, s/m * m = s.
    lag0, lag_step : float
        Time of the first lag of the correlation grid and its step, seconds.
    lags : int
        Number of lags L.
    transform : numpy.ndarray
        ``(2 Kb, L)`` float32: ``[cos; -sin](w tau) / (Kb P)`` so that ``[Re C, Im C] @ transform`` is
        each pair's correlation on the normalised energy scale.
    grid : Hierarchy
        Coarse and fine grids.
    fine_index, fine_frac : numpy.ndarray
        ``(G, P)``: for each fine point and pair, the flat index ``p * L + l`` in a frame's correlations
        of the lag just below the pair's delay, and the fraction of a step above it.
    coarse_a, coarse_b : numpy.ndarray
        ``(Gc * P,)`` range-maximum queries, one per coarse cell and pair: the offsets, in a frame's
        range-maximum table (``level * P * L + p * L + l``), of the two overlapping windows whose maximum
        is the maximum of the pair's correlation over the lags the cell's fine points read.
    levels : int
        Levels of the range-maximum table.
    max_filter : tuple of numpy.ndarray or None
        ``(P * L,)`` range-maximum queries (a, b) of the geometry-uncertainty max filter, if any.
    pair_vectors : numpy.ndarray
        ``(P, 3)`` ``(p_j - p_i) / c``: a pair's delay from direction u is ``u . d``, seconds.
    pair_offsets : numpy.ndarray
        ``(P,)`` ``p * L``, each pair's offset in a frame's correlations.
    coarse_windows : tuple of numpy.ndarray
        The coarse queries as :func:`_coarse_bounds` reads them: ``a`` and ``b`` ``(W,)``, the rows of the
        distinct windows in its frame-minor table of levels 1 and up (``(level - 1) * P * L + p * L + l``),
        and ``which`` ``(P * Gc,)``, each pair's and cell's window (pair-major).
    cell_index, cell_frac : numpy.ndarray
        ``(Gc, C, P)``: ``fine_index`` and ``fine_frac`` of each coarse cell's members.
    pair_columns : numpy.ndarray
        ``(3, P, 1)``: the components of ``pair_vectors``, each contiguous.
    distance : float or None
        Near-field steering: the sources' distance from the microphones' centroid divided by the speed of
        sound, s; ``None``: plane waves.
    centre : numpy.ndarray or None
        ``(3,)`` the microphones' centroid divided by the speed of sound, s.
    """

    bins: np.ndarray
    omega: np.ndarray
    pairs: np.ndarray
    positions: np.ndarray
    lag0: float
    lag_step: float
    lags: int
    transform: np.ndarray
    grid: Hierarchy
    fine_index: np.ndarray
    fine_frac: np.ndarray
    coarse_a: np.ndarray
    coarse_b: np.ndarray
    levels: int
    max_filter: tuple[np.ndarray, np.ndarray] | None = None
    pair_vectors: np.ndarray | None = None
    pair_offsets: np.ndarray | None = None
    coarse_windows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    cell_index: np.ndarray | None = None
    cell_frac: np.ndarray | None = None
    pair_columns: np.ndarray | None = None
    distance: float | None = None
    centre: np.ndarray | None = None

    @property
    def mics(self) -> int:
        return int(self.positions.shape[0])

    def pair_delays(self, u: np.ndarray) -> np.ndarray:
        """``(..., P)`` delay ``tau_i - tau_j`` in seconds of a source in directions ``u`` ``(..., 3)``.

        A plane wave, or with ``distance`` a spherical wave from ``distance`` (times c) away from the centroid.
        """
        if self.distance is None:
            return dot3(u, self.pair_vectors)
        d = self.mic_distances(u)
        return d[..., self.pairs[:, 0]] - d[..., self.pairs[:, 1]]

    def mic_distances(self, u: np.ndarray) -> np.ndarray:
        """``(..., M)`` travel time in seconds from the near-field source in directions ``u`` to each microphone."""
        return travel_times(u, self.positions, self.centre, self.distance)

    def mic_advances(self, u: np.ndarray) -> np.ndarray:
        """``(..., M)`` each microphone's phase advance over time, s: ``X_m = S exp(j w a_m)`` for a source at ``u``.

        ``u . p_m / c`` for a plane wave, minus the travel time for a near-field source (a common delay
        cancels in every use: pair differences and projections).
        """
        if self.distance is None:
            return dot3(u, self.positions)
        return -self.mic_distances(u)


def travel_times(u: np.ndarray, positions: np.ndarray, centre: np.ndarray, distance: float) -> np.ndarray:
    """``(..., M)`` travel time from a point ``distance`` away from ``centre`` in directions ``u`` to each microphone.

    All in seconds (positions and distances divided by the speed of sound); ``u`` is ``(..., 3)``.
    """
    diff = (centre + distance * np.asarray(u))[..., None, :] - positions
    return np.sqrt(np.add.reduce(diff * diff, axis=-1))


def band_bins(sample_rate: float, frame_length: int, f_low: float, f_high: float) -> np.ndarray:
    """Indices of the rfft bins whose centre frequency lies in ``[f_low, f_high]`` (DC excluded).

    Raises
    ------
    ValueError
        If the band holds no bin at this sample rate and frame length.
    """
    k = np.arange(frame_length // 2 + 1)
    f = k * sample_rate / frame_length
    sel = np.flatnonzero((f >= f_low) & (f <= min(f_high, sample_rate / 2)) & (k > 0))
    if sel.size == 0:
        raise ValueError(f"band {f_low:g}-{f_high:g} Hz holds no bin at {sample_rate:g} Hz, N={frame_length}")
    return sel


def make_tables(positions: np.ndarray, sample_rate: float, frame_length: int, band: Band = Band(),
                grid: SearchGrid = SearchGrid(), near_field: NearField = NearField(),
                speed_of_sound: float = SPEED_OF_SOUND, position_sigma: float = 0.0,
                speed_sigma: float = 0.0) -> SrpTables:
    """Precompute everything a search needs.

    Parameters
    ----------
    positions : numpy.ndarray
        ``(M, 3)`` microphone positions, metres, array frame.
    sample_rate : float
        Hz.
    frame_length : int
        FFT size N (K = N // 2 + 1 bins).
    band : Band
        ``f_low``, ``f_high`` in Hz (``f_high`` is clipped to the Nyquist frequency, after
        ``f_high_aperture`` raised it for a small array: :meth:`Band.top`).
    grid : SearchGrid
        Its ``level`` and ``coarse_level``: icosphere subdivisions of the fine and the coarse grid
        (``coarse_level >= level`` searches the fine grid exhaustively); ``oversample``: correlation lags
        per period of ``f_high`` (at least; small arrays get a finer step so that at least ``MIN_LAGS``
        lags span the possible delays).
    near_field : NearField
        Its ``source_distance`` (metres from the microphones' centroid): the grid, the refinement and the
        removal of found sources use the delays of a spherical wave from that distance (near-field
        steering, the model of :mod:`flowears.blocks.geometry`); None: plane waves.
    speed_of_sound : float
        m/s.
    position_sigma, speed_sigma : float
        Standard deviations of the microphone positions (m) and of the speed of sound (m/s).  When
        either is set, each pair's correlation is replaced by its running maximum over two standard
        deviations of the pair's delay on each side (ODAS's max filter): robust to a geometry known
        only that well, at the cost of sub-grid accuracy (the filter flattens each peak).  Default: off.
    """
    oversample = grid.oversample
    level, coarse_level, source_distance = grid.level, grid.coarse_level, near_field.source_distance
    pos = np.asarray(positions, dtype=np.float64)
    m = pos.shape[0]
    if m < 2:
        raise ValueError("SRP-PHAT needs at least 2 microphones")
    aperture = float(np.max(np.linalg.norm(pos[:, None] - pos[None], axis=-1)))
    f_low, f_high = band.f_low, band.top(aperture)
    bins = band_bins(sample_rate, frame_length, f_low, f_high)
    omega = 2 * np.pi * bins * sample_rate / frame_length
    f_top = float(bins[-1]) * sample_rate / frame_length
    pairs = np.array([(i, j) for i in range(m) for j in range(i + 1, m)], dtype=np.int64)
    scaled = pos / speed_of_sound
    dist = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
    # delay uncertainty of each pair: both positions and the speed of sound
    sig = np.sqrt(2 * position_sigma ** 2 / speed_of_sound ** 2
                  + (dist * speed_sigma / speed_of_sound ** 2) ** 2)
    reach = dist.max() / speed_of_sound + 2 * sig.max()
    lag_step = min(1.0 / (oversample * f_top), 2 * reach / MIN_LAGS)
    span = reach + 4 * lag_step
    lags = int(np.ceil(2 * span / lag_step)) + 1
    lag0 = -span
    tau = lag0 + lag_step * np.arange(lags)
    kb, p = bins.size, pairs.shape[0]
    ph = np.outer(omega, tau)
    transform = (np.concatenate([np.cos(ph), -np.sin(ph)]) / (kb * p)).astype(np.float32)

    hier = hierarchy(level, min(coarse_level, level))
    d = scaled[pairs[:, 1]] - scaled[pairs[:, 0]]
    near = None if source_distance is None else float(source_distance) / speed_of_sound
    centre = scaled.mean(axis=0)
    if near is None:
        fine_delays = dot3(hier.fine.points, d)
    else:
        times = travel_times(hier.fine.points, scaled, centre, near)
        fine_delays = times[:, pairs[:, 0]] - times[:, pairs[:, 1]]
    fine_lags = (fine_delays - lag0) / lag_step                        # (G, P) in lag steps
    i0 = np.clip(np.floor(fine_lags).astype(np.int64), 0, lags - 2)
    fine_index = i0 + np.arange(p) * lags
    fine_frac = (fine_lags - i0).astype(np.float32)
    # each coarse cell bounds the interpolated energy of its own fine points: per pair, the maximum over
    # the lags their interpolation reads
    cell = i0[hier.members]                                              # (Gc, C, P)
    lo = cell.min(axis=1)
    hi = cell.max(axis=1) + 1
    level_q = np.floor(np.log2(hi - lo + 1)).astype(np.int64)
    base = level_q * (p * lags) + np.arange(p) * lags
    coarse_a = (base + lo).ravel()
    coarse_b = (base + hi - (1 << level_q) + 1).ravel()
    levels = int(level_q.max()) + 1
    filt = None
    half = np.ceil(2 * sig / lag_step).astype(np.int64)                 # (P,) half-widths, lags
    if half.max() > 0:
        l_idx = np.arange(lags)
        f_lo = np.clip(l_idx[None, :] - half[:, None], 0, lags - 1)
        f_hi = np.clip(l_idx[None, :] + half[:, None], 0, lags - 1)
        f_level = np.floor(np.log2(f_hi - f_lo + 1)).astype(np.int64)
        f_base = f_level * (p * lags) + (np.arange(p) * lags)[:, None]
        filt = ((f_base + f_lo).ravel(), (f_base + f_hi - (1 << f_level) + 1).ravel())
        levels = max(levels, int(f_level.max()) + 1)
    # the same queries pair-major, each distinct window once, as rows of the table of levels 1 and up of
    # :func:`_coarse_bounds` (every window spans two lags at least)
    gc = hier.coarse.size
    pm = np.stack([coarse_a.reshape(gc, p).T.ravel(), coarse_b.reshape(gc, p).T.ravel()], axis=1) - p * lags
    windows, which = np.unique(pm, axis=0, return_inverse=True)
    coarse_windows = (windows[:, 0].copy(), windows[:, 1].copy(), which.ravel())
    return SrpTables(bins, omega, pairs, scaled, float(lag0), float(lag_step), lags, transform, hier,
                     fine_index, fine_frac, coarse_a, coarse_b, levels, filt, d, np.arange(p) * lags,
                     coarse_windows, fine_index[hier.members], fine_frac[hier.members],
                     np.ascontiguousarray(d.T)[:, :, None], near, centre)


# --------------------------------------------------------------------------------------------- stages
def weighted_phat(spectra: np.ndarray, weights: np.ndarray | None,
                  bins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whitened, weighted spectra of the band (eq 5): ``zeta X / |X|``, as real and imaginary parts.

    Parameters
    ----------
    spectra : numpy.ndarray
        ``(T, M, K)`` complex.
    weights : numpy.ndarray or None
        ``(T, M, K)`` in [0, 1]; ``None`` is plain PHAT (all weights 1).
    bins : numpy.ndarray
        ``(Kb,)`` band bins.

    Returns
    -------
    tuple of numpy.ndarray
        Real and imaginary parts, each ``(M, T, Kb)`` float32, microphone-major so that each
        microphone's frames are contiguous.  (Complex products are computed from real ones throughout:
        numpy's complex multiply rounds differently in its vector loop and its tail loop, which would make
        results depend on the batch size.)
    """
    # a band is a run of bins: a slice reads them without the copy of fancy indexing
    band = slice(int(bins[0]), int(bins[-1]) + 1) if bins.size == bins[-1] - bins[0] + 1 else bins
    x = np.asarray(spectra)[..., band].transpose(1, 0, 2)
    re = np.ascontiguousarray(x.real, dtype=np.float32)
    im = np.ascontiguousarray(x.imag, dtype=np.float32)
    scale = np.sqrt(re * re + im * im)
    scale += np.float32(EPS)
    np.divide(np.float32(1.0), scale, out=scale)
    if weights is not None:
        w = np.asarray(weights)[..., band].astype(np.float32).transpose(1, 0, 2)
        # bins weighted below 1e-6 count for nothing; dropping them keeps products out of the float32
        # subnormal range, where arithmetic is a hundred times slower
        scale *= np.where(w >= np.float32(1e-6), w, np.float32(0))
    re *= scale
    im *= scale
    return re, im


def pair_blocks(m: int) -> list[tuple[int, slice]]:
    """The pairs ``(i, j > i)`` of :func:`make_tables`'s order, grouped by ``i``: ``(i, slice of pair indices)``.

    Each group's second microphones are the contiguous run ``i + 1 ... M - 1``, so a group's products are
    one broadcast operation on slices (no gathered copies).
    """
    out, start = [], 0
    for i in range(m - 1):
        out.append((i, slice(start, start + m - 1 - i)))
        start += m - 1 - i
    return out


def pair_products(a: np.ndarray, b: np.ndarray, pairs: np.ndarray, same: np.ndarray, cross: np.ndarray) -> None:
    """For each pair ``(i, j)``, ``same = a_j a_i + b_j b_i`` and ``cross = a_j b_i - b_j a_i``, in place.

    ``a`` and ``b`` are ``(M, n)`` float32 rows per microphone, ``same`` and ``cross`` ``(P, n)``.  With
    ``(a, b)`` the real and imaginary parts of the spectra they are the cross-spectra's; with the sines and
    cosines of the microphones' phases, the cosines and sines of the pairs' phase differences.  Few columns:
    each product is one gathered operation; many: one broadcast operation per first microphone on slices
    (no gathered copies).  Both are the same products and sums, so the same bits.
    """
    m = a.shape[0]
    if a.shape[1] <= GATHER_COLUMNS:
        first, second = pairs[:, 0], pairs[:, 1]
        ai, bi, aj, bj = a[first], b[first], a[second], b[second]
        tmp = np.empty_like(ai)
        np.multiply(aj, ai, out=same)
        same += np.multiply(bj, bi, out=tmp)
        np.multiply(aj, bi, out=cross)
        cross -= np.multiply(bj, ai, out=tmp)
        return
    tmp = np.empty((m - 1, a.shape[1]), dtype=np.float32)
    for i, sl in pair_blocks(m):
        tb = tmp[:sl.stop - sl.start]
        np.multiply(a[i + 1:], a[i], out=same[sl])
        same[sl] += np.multiply(b[i + 1:], b[i], out=tb)
        np.multiply(a[i + 1:], b[i], out=cross[sl])
        cross[sl] -= np.multiply(b[i + 1:], a[i], out=tb)


def cross_spectra(y: tuple[np.ndarray, np.ndarray], tables: SrpTables) -> np.ndarray:
    """Each pair's weighted cross-spectrum ``Y_i conj(Y_j)`` and its magnitude ``zeta_i zeta_j``.

    Parameters
    ----------
    y : tuple of numpy.ndarray
        Real and imaginary parts of the weighted spectra, each ``(M, T, Kb)``.

    Returns
    -------
    numpy.ndarray
        ``(3, P, T, Kb)`` float32: real part, imaginary part and magnitude (pair-major, so that each pair's
        frames are contiguous; one array, so that the smoothing runs over all three at once).
    """
    m = y[0].shape[0]
    out = np.empty((3, tables.pairs.shape[0]) + y[0].shape[1:], dtype=np.float32)
    # frames and bins flattened: long contiguous rows broadcast faster
    yr, yi = (v.reshape(m, -1) for v in y)
    cr, ci, mag = out.reshape(3, tables.pairs.shape[0], -1)
    pair_products(yr, yi, tables.pairs, cr, ci)
    np.multiply(cr, cr, out=mag)
    mag += ci * ci
    np.sqrt(mag, out=mag)
    return out


def correlations(cr: np.ndarray, ci: np.ndarray, tables: SrpTables) -> np.ndarray:
    """Each pair's correlation on the lag grid from its cross-spectrum, normalised energy scale.

    Parameters
    ----------
    cr, ci : numpy.ndarray
        ``(P, T, Kb)`` real and imaginary parts of the pair cross-spectra.

    Returns
    -------
    numpy.ndarray
        ``(T, P, L)`` float32.
    """
    p, t, kb = cr.shape
    cos_t, sin_t = tables.transform[:kb], tables.transform[kb:]
    # one (P, Kb) @ (Kb, L) product per frame (numpy's stacked matmul calls BLAS once per frame): a frame's
    # rows then sit at the same place of a product of the same shape whatever the batch.  Stacking frames
    # into one taller product does not give that: BLAS kernels work in tiles of rows, and a row at another
    # offset of a tile can be summed in another order (measured with OpenBLAS's Haswell kernels).
    out = np.matmul(np.ascontiguousarray(cr.transpose(1, 0, 2)), cos_t)
    out += np.matmul(np.ascontiguousarray(ci.transpose(1, 0, 2)), sin_t)
    return out


def cross_correlations(y: tuple[np.ndarray, np.ndarray], tables: SrpTables) -> np.ndarray:
    """Each pair's correlation on the lag grid, normalised energy scale: ``(T, P, L)`` float32.

    ``y`` holds the real and imaginary parts of the weighted spectra, each ``(M, T, Kb)``.
    """
    cross = cross_spectra(y, tables)
    return correlations(cross[0], cross[1], tables)


class CrossSpectrumSmoother:
    """Recursive average of the pair cross-spectra over frames, ``S = a S' + (1 - a) C``.

    Speech from one talker keeps its inter-microphone phases from frame to frame while diffuse noise and
    late reverberation do not, so averaging a few frames raises the direct path above them; two talkers
    who take turns within the averaging time both stay in the map.  The state starts at zero.

    Parameters
    ----------
    pairs, bins : int
        P and Kb.
    alpha : float
        ``a`` in [0, 1): 0 keeps every frame as it is.
    """

    def __init__(self, pairs: int, bins: int, alpha: float) -> None:
        self.alpha = float(alpha)
        self.shape = (3, pairs, bins)
        self.reset()

    def reset(self) -> None:
        self.state = np.zeros(self.shape, dtype=np.float32)

    def process(self, cross: np.ndarray) -> None:
        """Smooth the ``(3, P, T, Kb)`` cross-spectra of :func:`cross_spectra` along T, in place."""
        if self.alpha == 0.0 or not cross.shape[2]:
            return
        a, b = np.float32(self.alpha), np.float32(1.0 - self.alpha)
        cross *= b
        prev = self.state
        tmp = np.empty_like(prev)
        for i in range(cross.shape[2]):      # the same float32 operations for every frame: batch-invariant
            row = cross[:, :, i]
            row += np.multiply(prev, a, out=tmp)
            prev = row
        self.state = prev.copy()


def _sample_fine(r: np.ndarray, tables: SrpTables, cand: np.ndarray, frames: np.ndarray | None = None,
                 cells: np.ndarray | None = None) -> np.ndarray:
    """Energies of fine points, correlations linearly interpolated: ``(T', n)``.

    The points are ``cand`` (``(T', n)`` fine indices), or all the members of coarse ``cells`` (``(T', k)``,
    ``n = k C``; gathered cell by cell, which copies whole rows).  ``frames`` (``(T',)``) are the frames of
    ``r`` they belong to (default: all, in order).
    """
    t = cand.shape[0] if cells is None else cells.shape[0]
    p, l = r.shape[1:]
    if cells is None:
        idx, frac = tables.fine_index[cand], tables.fine_frac[cand]
    else:
        idx = tables.cell_index[cells].reshape(t, -1, p)
        frac = tables.cell_frac[cells].reshape(t, -1, p)
    idx += ((np.arange(t) if frames is None else frames) * (p * l))[:, None, None]
    flat = r.reshape(-1)
    v0 = flat.take(idx)
    v1 = flat[1:].take(idx)                   # the lag above
    v1 -= v0
    v1 *= frac
    v1 += v0
    return v1.sum(axis=-1)


def _sample_cubic(r: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Sum over pairs of ``r`` at fractional lags ``x`` (``(T, n, P)``), Catmull-Rom interpolated."""
    t, p, l = r.shape
    i1 = np.floor(x).astype(np.int64)
    np.clip(i1, 1, l - 3, out=i1)
    f = (x - i1).astype(np.float32)
    i1 += (np.arange(p) * l)[None, None, :] + (np.arange(t) * p * l)[:, None, None]
    flat = r.reshape(-1)
    vm, v0, v1, v2 = (np.take(flat, i1 + o) for o in (-1, 0, 1, 2))
    val = v0 + 0.5 * f * (v1 - vm + f * (2 * vm - 5 * v0 + 4 * v1 - v2 + f * (3 * (v0 - v1) + v2 - vm)))
    return val.sum(axis=-1)


def _lag_positions(u: np.ndarray, tables: SrpTables) -> np.ndarray:
    return (tables.pair_delays(u) - tables.lag0) / tables.lag_step


def _range_max_table(r: np.ndarray, levels: int) -> np.ndarray:
    """``(T, levels, P * L)``: level j holds the maximum of ``r`` over the 2**j lags from each lag on.

    A frame's levels are contiguous (its queries stay in cache) and each level runs over all the pairs
    of a frame at once (long contiguous rows); near the end of a pair's lags a window runs into the next
    pair's, but no query reads those positions.
    """
    t = r.shape[0]
    flat = r.reshape(t, -1)
    n = flat.shape[1]
    table = np.empty((t, levels, n), dtype=np.float32)
    table[:, 0] = flat
    for j in range(1, levels):
        s = 1 << (j - 1)
        np.maximum(table[:, j - 1, :n - s], table[:, j - 1, s:], out=table[:, j, :n - s])
        table[:, j, n - s:] = table[:, j - 1, n - s:]
    return table


def _range_max(table: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(T, n)`` maxima of the two overlapping windows at offsets ``a`` and ``b`` of each frame's table."""
    per_frame = table.reshape(table.shape[0], -1)
    va = per_frame.take(a, axis=1)          # one index vector for every frame: no (T, n) index arrays
    np.maximum(va, per_frame.take(b, axis=1), out=va)
    return va


def max_filter(r: np.ndarray, tables: SrpTables) -> np.ndarray:
    """Each pair's correlation replaced by its running maximum over the pair's delay uncertainty."""
    if tables.max_filter is None:
        return r
    t, p, l = r.shape
    return _range_max(_range_max_table(r, tables.levels), *tables.max_filter).reshape(t, p, l)


def pair_sum(x: np.ndarray, overwrite: bool = False) -> np.ndarray:
    """Sum over the leading (pair) axis of ``(P, ...)`` in the order numpy sums a contiguous last axis.

    numpy adds up to 128 numbers with eight interleaved partial sums, combined as a tree, then adds the rest
    one by one; the same operations on whole pair-major arrays give the bits of ``x.T.sum(-1)`` without
    numpy's per-row overhead.  Longer axes fall back to numpy.  ``overwrite``: ``x`` is a temporary whose
    first rows may hold the partial sums.
    """
    n = x.shape[0]
    if n > 128:
        return np.ascontiguousarray(np.moveaxis(x, 0, -1)).sum(axis=-1)
    if n < 8:
        s = x[0].copy()
        for i in range(1, n):
            s += x[i]
        return s
    m = n - n % 8
    acc = x[:8] if overwrite else x[:8].copy()
    for i in range(8, m, 8):
        acc += x[i:i + 8]
    a = acc[0::2] + acc[1::2]                # r0 + r1, r2 + r3, r4 + r5, r6 + r7
    b = a[0::2] + a[1::2]
    s = b[0] + b[1]
    for i in range(m, n):
        s += x[i]
    return s


def _coarse_bounds(r: np.ndarray, tables: SrpTables) -> np.ndarray:
    """Upper bounds of the interpolated energy of each coarse cell's fine points: ``(T, Gc)``.

    Frame-minor layout: the range-maximum table is ``(levels - 1) * P * L`` rows of T values (from level 1:
    every window spans at least two lags), each distinct window's maximum is computed once, and the sum over
    pairs runs over whole rows.
    """
    t, p, l = r.shape
    n = p * l
    flat = r.reshape(t, n).T                                            # (P L, T) view
    table = np.empty((tables.levels - 1, n, t), dtype=np.float32)
    np.maximum(flat[:-1], flat[1:], out=table[0, :-1])
    table[0, -1] = flat[-1]
    for j in range(1, tables.levels - 1):
        s = 1 << j
        np.maximum(table[j - 1, :n - s], table[j - 1, s:], out=table[j, :n - s])
        table[j, n - s:] = table[j - 1, n - s:]
    rows = table.reshape(-1, t)
    a, b, which = tables.coarse_windows
    va = rows.take(a, axis=0)
    np.maximum(va, rows.take(b, axis=0), out=va)                        # each distinct window's maximum
    bound = pair_sum(va.take(which, axis=0).reshape(p, -1, t), overwrite=True)   # (Gc, T)
    return np.ascontiguousarray(bound.T)


_CUBIC_TAPS = np.arange(-1, 3).reshape(4, 1, 1)   # Catmull-Rom reads the lags i - 1 ... i + 2
_C2_WEIGHTS = np.array([2.5, 2.0, 0.5]).reshape(3, 1, 1)
_POLY_WEIGHTS = np.array([1.0, 3.0, 6.0]).reshape(3, 1, 1)


def _energy_derivatives(r: np.ndarray, u: np.ndarray, e1: np.ndarray, e2: np.ndarray, tables: SrpTables,
                        base: np.ndarray | None = None) -> np.ndarray:
    """Energy at ``u`` (``(T, 3)``) and its gradient and Hessian on the tangent plane ``(e1, e2)``.

    The correlations are Catmull-Rom interpolated and differentiated analytically.  On the tangent plane,
    ``u(x) = (u + x1 e1 + x2 e2) / |.|`` gives each pair's delay ``tau(x) = tau + x . g - tau |x|^2 / 2``
    with ``g_a = e_a . d``, so the gradient is ``sum R' g`` and the Hessian ``sum (R'' g g^T - R' tau I)``.
    ``base`` is ``(P, T)``: each pair's and frame's offset in the flattened ``r`` (computed if not given).

    Returns
    -------
    numpy.ndarray
        ``(6, T)`` float64: energy, g1, g2, h11, h12, h22 (units of seconds for the delays).
    """
    t, p, l = r.shape
    if base is None:
        base = _pair_frame_offsets(tables, t, l)
    if tables.distance is not None:
        return _near_energy_derivatives(r, u, e1, e2, tables, base)
    # pair-major (P, T) arrays: long contiguous loops, and sums over pairs as whole-array operations
    # (pair_sum).  Every value is the same float64 operations in the same order as the textbook
    # expressions in the comments, so the same bits; several are computed at once on stacked arrays.
    vec = np.empty((3, 3, 1, t))                                               # (3 comp, 3, 1, T)
    vec[:, 0, 0] = e1.T
    vec[:, 1, 0] = e2.T
    vec[:, 2, 0] = u.T
    cols = tables.pair_columns                                                 # (3 comp, P, 1)
    tg = vec[0] * cols[0]                                                      # (3, P, T): g1, g2, tau = d . e1,
    tg += vec[1] * cols[1]                                                     # d . e2, d . u (as dot3)
    tg += vec[2] * cols[2]
    tau = tg[2]
    inv = 1.0 / tables.lag_step
    x = tau - tables.lag0
    x *= inv
    lo = np.floor(x)
    np.fmax(lo, 1.0, out=lo)
    np.fmin(lo, l - 3.0, out=lo)
    f = x - lo                                           # fraction above the lag i = clip(floor(x), 1, L - 3)
    i1 = lo.astype(np.int64)
    i1 += base
    v = r.reshape(-1).take(i1 + _CUBIC_TAPS).astype(np.float64)    # (4, P, T): lags i - 1 ... i + 2
    vm, v0, v1, v2 = v
    half = v[2:] - vm
    half *= 0.5                                          # c1 = 0.5 (v1 - vm), and 0.5 (v2 - vm)
    c1 = half[0]
    w = v[1:] * _C2_WEIGHTS                              # 2.5 v0, 2 v1, 0.5 v2
    c2 = vm - w[0]
    c2 += w[1]
    c2 -= w[2]                                           # c2 = vm - 2.5 v0 + 2 v1 - 0.5 v2
    c3 = v0 - v1
    c3 *= 1.5
    c3 += half[1]                                        # c3 = 0.5 (v2 - vm) + 1.5 (v0 - v1)
    poly = f * _POLY_WEIGHTS                             # f, 3 f, 6 f
    poly *= c3
    poly[0] += c2
    c2 *= 2.0
    poly[1:] += c2
    poly[:2] *= f
    poly[:2] += c1
    terms = np.empty((7, p, t))
    np.multiply(poly[0], f, out=terms[0])
    terms[0] += v0                                       # R = v0 + f (c1 + f (c2 + f c3))
    d1 = poly[1]
    d1 *= inv                                            # R' = (c1 + f (2 c2 + 3 f c3)) / step
    d2 = poly[2]
    d2 *= 1.0 / tables.lag_step ** 2                     # R'' = (2 c2 + 6 f c3) / step^2
    np.multiply(d1, tg[:2], out=terms[1:3])              # R' g1, R' g2
    np.multiply(d1, tau, out=terms[6])                   # R' tau
    np.multiply(d2, tg[0], out=f)
    np.multiply(f, tg[:2], out=terms[3:5])               # R'' g1 g1, R'' g1 g2
    np.multiply(d2, tg[1], out=f)
    np.multiply(f, tg[1], out=terms[5])                  # R'' g2 g2
    sums = pair_sum(terms.transpose(1, 0, 2), overwrite=True)    # (7, T)
    sums[3] -= sums[6]                                   # the Hessian's curvature term - sum R' tau
    sums[5] -= sums[6]
    return sums[:6]


def _energy_at(r: np.ndarray, u: np.ndarray, tables: SrpTables, base: np.ndarray) -> np.ndarray:
    """``(T,)`` float64: the energy of :func:`_energy_derivatives` alone (the same bits, a third of the work)."""
    l = r.shape[2]
    if tables.distance is not None:
        x = (tables.pair_delays(u).T - tables.lag0) / tables.lag_step
        return pair_sum(_catmull_rom(r, x, base, tables.lag_step, derivatives=False)[0])
    vec = u.T.copy()[:, None, :]                                               # (3 comp, 1, T)
    cols = tables.pair_columns
    tau = vec[0] * cols[0]
    tau += vec[1] * cols[1]
    tau += vec[2] * cols[2]
    x = tau - tables.lag0
    x *= 1.0 / tables.lag_step
    lo = np.floor(x)
    np.fmax(lo, 1.0, out=lo)
    np.fmin(lo, l - 3.0, out=lo)
    f = x - lo
    i1 = lo.astype(np.int64)
    i1 += base
    v = r.reshape(-1).take(i1 + _CUBIC_TAPS).astype(np.float64)
    vm, v0, v1, v2 = v
    half = v[2:] - vm
    half *= 0.5
    w = v[1:] * _C2_WEIGHTS
    c2 = vm - w[0]
    c2 += w[1]
    c2 -= w[2]
    c3 = v0 - v1
    c3 *= 1.5
    c3 += half[1]
    val = f * c3
    val += c2
    val *= f
    val += half[0]
    val *= f
    val += v0
    return np.ascontiguousarray(val.T).sum(axis=-1)             # few rows: numpy's own sum is quicker


def _catmull_rom(r: np.ndarray, x: np.ndarray, base: np.ndarray, step: float,
                 derivatives: bool = True) -> tuple[np.ndarray, ...]:
    """Catmull-Rom interpolation of the correlations ``r`` ``(T, P, L)`` at lag positions ``x`` ``(P, T)``.

    Returns the values ``(P, T)`` float64, and with ``derivatives`` their first and second derivatives with
    respect to the delay (per second and per second squared; ``step`` is the lag step in seconds).
    """
    l = r.shape[2]
    lo = np.clip(np.floor(x), 1.0, l - 3.0)
    f = x - lo
    v = r.reshape(-1).take(lo.astype(np.int64) + base + _CUBIC_TAPS).astype(np.float64)   # lags i - 1 ... i + 2
    vm, v0, v1, v2 = v
    c1 = 0.5 * (v1 - vm)
    c2 = vm - 2.5 * v0 + 2.0 * v1 - 0.5 * v2
    c3 = 0.5 * (v2 - vm) + 1.5 * (v0 - v1)
    value = v0 + f * (c1 + f * (c2 + f * c3))
    if not derivatives:
        return (value,)
    return value, (c1 + f * (2.0 * c2 + 3.0 * f * c3)) / step, (2.0 * c2 + 6.0 * f * c3) / step ** 2


def _near_energy_derivatives(r: np.ndarray, u: np.ndarray, e1: np.ndarray, e2: np.ndarray, tables: SrpTables,
                             base: np.ndarray) -> np.ndarray:
    """:func:`_energy_derivatives` for near-field steering (a spherical wave from ``tables.distance``).

    With ``s = centre + rho u(x)`` on the tangent-plane curve ``u(x) = (u + x1 e1 + x2 e2) / |.|``, each
    microphone's travel time ``D = |s - p|`` has, with ``n = (s - p) / D``, the derivatives
    ``D_a = rho n . e_a`` and ``D_ab = rho^2 (delta_ab - (n . e_a)(n . e_b)) / D - delta_ab rho n . u``;
    a pair's delay is the difference of its microphones'.  Energy, gradient and Hessian then follow as
    ``sum R``, ``sum R' tau_a`` and ``sum (R'' tau_a tau_b + R' tau_ab)``.
    """
    rho = tables.distance
    src = tables.centre + rho * u                                          # (T, 3)
    diff = src[None, :, :] - tables.positions[:, None, :]                   # (M, T, 3)
    dist = np.sqrt(np.add.reduce(diff * diff, axis=-1))                    # (M, T)
    n = diff / dist[..., None]
    a = np.add.reduce(n * e1, axis=-1)
    b = np.add.reduce(n * e2, axis=-1)
    w = np.add.reduce(n * u, axis=-1)
    rho2 = rho * rho / dist
    mic = np.stack([dist, rho * a, rho * b, rho2 * (1.0 - a * a) - rho * w, -rho2 * a * b,
                    rho2 * (1.0 - b * b) - rho * w])                       # (6, M, T)
    i, j = tables.pairs[:, 0], tables.pairs[:, 1]
    tau, t1, t2, t11, t12, t22 = mic[:, i] - mic[:, j]                     # each (P, T)
    value, d1, d2 = _catmull_rom(r, (tau - tables.lag0) / tables.lag_step, base, tables.lag_step)
    terms = np.stack([value, d1 * t1, d1 * t2, d2 * t1 * t1 + d1 * t11, d2 * t1 * t2 + d1 * t12,
                      d2 * t2 * t2 + d1 * t22], axis=1)                    # (P, 6, T)
    return pair_sum(terms, overwrite=True)


def _pair_frame_offsets(tables: SrpTables, t: int, lags: int) -> np.ndarray:
    """``(P, T)`` offsets of each pair's and frame's correlation in a flattened ``(T, P, L)`` array."""
    p = tables.pair_offsets.shape[0]
    return tables.pair_offsets[:, None] + np.arange(t) * (p * lags)


def _refine(r: np.ndarray, u: np.ndarray, tables: SrpTables, steps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_refine_numpy`, compiled where numba is installed (:mod:`.compiled`: the same bits, frame by frame)."""
    got = compiled.refine(r, u, tables, steps)
    return _refine_numpy(r, u, tables, steps) if got is None else got


def _refine_numpy(r: np.ndarray, u: np.ndarray, tables: SrpTables, steps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Newton's method on the sphere with a trust region, from the best grid point ``u`` (``(T, 3)``).

    A step goes to the maximum of the local quadratic model if the model is concave and its maximum
    lies within the trust radius (first half a grid spacing), else by the radius towards it (or up the
    gradient where the model is not concave), after which the radius may double (up to two spacings);
    a step that lowers the energy is refused and the radius halved.  Returns the refined unit vectors
    and their energies (float32).
    """
    t, p, l = r.shape
    radius = np.full(t, tables.grid.fine.spacing / 2)
    max_radius = 2 * tables.grid.fine.spacing
    base = _pair_frame_offsets(tables, t, l)
    e1, e2 = tangent_basis(u)
    frame = np.stack((u, e1, e2))                                      # (3, T, 3): u, e1, e2
    state = _energy_derivatives(r, u, e1, e2, tables, base)            # (6, T)
    for k in range(steps):
        val, g1, g2, h11, h12, h22 = state
        det = h11 * h22 - h12 * h12
        concave = (h11 < 0) & (det > 0)
        safe = np.where(concave, det, 1.0)
        grad = state[1:3]
        step = h12 * grad[::-1]                                        # h12 g2, h12 g1
        step -= state[[5, 3]] * grad                                   # - h22 g1, - h11 g2
        step /= safe                                                   # the model's maximum
        norm = np.maximum(np.hypot(step[0], step[1]), 1e-300)
        newton = concave & (norm <= radius)
        gnorm = np.maximum(np.hypot(g1, g2), 1e-300)
        # a concave model whose maximum is too far: towards it, by the radius; otherwise up the gradient
        scale = np.where(concave, radius / norm, radius / gnorm)
        step = np.where(newton, step, np.where(concave, step, grad) * scale)
        u, e1, e2 = frame
        cand = u + step[0][:, None] * e1 + step[1][:, None] * e2
        cand /= np.sqrt(np.add.reduce(cand * cand, axis=1, keepdims=True))
        if k == steps - 1:
            # the last step needs only the energy: no derivatives, no tangent plane to move on from
            new_val = _energy_at(r, cand, tables, base)
            ok = new_val >= val
            return np.where(ok[:, None], cand, u), np.where(ok, new_val, val).astype(np.float32)
        c1, c2 = tangent_basis(cand)
        new = _energy_derivatives(r, cand, c1, c2, tables, base)
        ok = new[0] >= val
        frame = np.where(ok[None, :, None], np.stack((cand, c1, c2)), frame)
        state = np.where(ok, new, state)
        # a full step that worked may be followed by a longer one; a refused one by a shorter one
        radius = np.where(ok, np.where(newton, radius, np.minimum(2 * radius, max_radius)), radius / 2)
    return frame[0], state[0].astype(np.float32)


def _best_of(r: np.ndarray, tables: SrpTables, cand: np.ndarray | None = None, frames: np.ndarray | None = None,
             cells: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Best fine point of each frame among ``cand`` or the members of ``cells`` (:func:`_sample_fine`), and its
    energy."""
    e = _sample_fine(r, tables, cand, frames, cells)
    j = np.argmax(e, axis=1)
    rows = np.arange(e.shape[0])
    if cand is None:
        cand = tables.grid.members[cells].reshape(e.shape[0], -1)
    return cand[rows, j], e[rows, j]


def search(r: np.ndarray, tables: SrpTables, candidates: int = 2, max_cells: int = 4,
           exhaustive: bool = False, refine: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Find the direction of maximum energy of every frame.

    The coarse cells are visited in the order of their upper bounds, ``candidates`` at a time: first
    for every frame, then again for the frames whose next bound still exceeds the best fine energy found
    (branch and bound), up to ``max_cells``.  Unless that cap is reached, the best fine point is the one
    an exhaustive search of the fine grid finds.

    Parameters
    ----------
    r : numpy.ndarray
        ``(T, P, L)`` correlations from :func:`correlations`.
    candidates : int
        Coarse cells examined at a time.
    max_cells : int
        Most coarse cells examined in a frame.
    exhaustive : bool
        Evaluate every fine point instead (the reference for speed and correctness).
    refine : bool
        Refine off the grid.

    Returns
    -------
    u : numpy.ndarray
        ``(T, 3)`` unit vectors.
    energy : numpy.ndarray
        ``(T,)`` float32, normalised scale.
    """
    t = r.shape[0]
    fine = tables.grid.fine
    n_cells = tables.grid.coarse.size
    if exhaustive or n_cells == fine.size:
        idx, _ = _best_of(r, tables, np.broadcast_to(np.arange(fine.size), (t, fine.size)))
    else:
        # few frames: frame by frame in C; more: numpy's frame-minor tables (faster from about 8 frames on)
        bound = compiled.coarse_bounds(r, tables) if t <= FEW_FRAMES else None
        if bound is None:
            bound = _coarse_bounds(r, tables)
        cap = min(max_cells, n_cells)
        if cap < n_cells and t == 1:
            # one frame (live): the same selection on the row itself, without take_along_axis's index arrays
            first = np.argpartition(-bound[0], cap - 1)[:cap]
            order = first[np.argsort(-bound[0, first], kind="stable")][None]
        elif cap < n_cells:
            order = np.argpartition(-bound, cap - 1, axis=1)[:, :cap]
            rank = np.argsort(-np.take_along_axis(bound, order, axis=1), axis=1, kind="stable")
            order = np.take_along_axis(order, rank, axis=1)
        else:
            order = np.argsort(-bound, axis=1, kind="stable")
        idx = compiled.fine_search(r, tables, bound, order, candidates)
        if idx is None:
            idx = _branch_and_bound(r, tables, bound, order, candidates)
    u = fine.points[idx]
    if not refine:
        e = _sample_cubic(r, _lag_positions(u[:, None, :], tables))[:, 0]
        return u, e
    return _refine(r, u, tables)


def _branch_and_bound(r: np.ndarray, tables: SrpTables, bound: np.ndarray, order: np.ndarray,
                      candidates: int) -> np.ndarray:
    """``(T,)`` the best fine point of each frame, visiting its cells in ``order`` (``(T, cap)``), ``candidates``
    at a time, while the next cell's bound (``bound``, ``(T, Gc)``) exceeds the best energy found."""
    t, cap = order.shape
    k = min(candidates, cap)
    idx, best = _best_of(r, tables, cells=order[:, :k])
    rows_all = np.arange(t)
    while k < cap:
        rows = np.flatnonzero(bound[rows_all, order[:, k]] > best)
        if rows.size == 0:
            break
        k2 = min(k + candidates, cap)
        i2, e2 = _best_of(r, tables, frames=rows, cells=order[rows, k:k2])
        win = e2 > best[rows]
        idx[rows[win]] = i2[win]
        best[rows[win]] = e2[win]
        k = k2
    return idx


def project_out(y: tuple[np.ndarray, np.ndarray], u: np.ndarray,
                tables: SrpTables) -> tuple[np.ndarray, np.ndarray]:
    """Remove from every bin the component of the weighted spectra along the steering vector of ``u``.

    Parameters
    ----------
    y : tuple of numpy.ndarray
        Real and imaginary parts of the weighted spectra, each ``(M, T, Kb)``.
    u : numpy.ndarray
        ``(T, 3)`` directions of the sources found.

    Returns
    -------
    tuple of numpy.ndarray
        ``y - a (a^H y) / M`` with ``a`` the steering vectors, same layout.
    """
    yr, yi = y
    m_count = tables.mics
    # mic m hears a plane wave from u at tau_m = -u . p_m / c: X_m = S exp(-j w tau_m) = S exp(j ph)
    ph = (tables.mic_advances(u).T[:, :, None] * tables.omega[None, None, :]).astype(np.float32)
    c, s = np.cos(ph), np.sin(ph)                                          # (M, T, Kb)
    br = np.zeros(yr.shape[1:], dtype=np.float32)                         # beta = sum_m conj(a_m) y_m / M
    bi = np.zeros(yr.shape[1:], dtype=np.float32)
    tmp = np.empty_like(br)
    for m in range(m_count):
        br += np.multiply(c[m], yr[m], out=tmp)
        br += np.multiply(s[m], yi[m], out=tmp)
        bi += np.multiply(c[m], yi[m], out=tmp)
        bi -= np.multiply(s[m], yr[m], out=tmp)
    inv = np.float32(1.0 / m_count)
    br *= inv
    bi *= inv
    out_r = np.empty_like(yr)
    out_i = np.empty_like(yi)
    for m in range(m_count):
        # y - a beta
        np.subtract(yr[m], np.multiply(c[m], br, out=tmp), out=out_r[m])
        out_r[m] += np.multiply(s[m], bi, out=tmp)
        np.subtract(yi[m], np.multiply(c[m], bi, out=tmp), out=out_i[m])
        out_i[m] -= np.multiply(s[m], br, out=tmp)
    return out_r, out_i


def remove_source(cross: np.ndarray, u: np.ndarray, energy: np.ndarray, tables: SrpTables,
                  weight_mean: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Subtract the cross-spectra of a plane wave from ``u`` fitted to the map (CLEAN), in place.

    In each bin the plane wave's amplitude is the smaller of (a) the bin's steered cross-spectrum at ``u``
    (mean over pairs of ``Re(C e^{j w tau})``, at least 0) and (b) the mean weight ``zeta_i zeta_j`` of the
    bin over pairs, scaled so that the wave's energy is the energy found.  (a) alone would also take what
    another source puts in the bins where its steering vector and this one's coincide (on the symmetric
    cube, two talkers 90 degrees apart share every pair delay along x and z); (b) keeps the removal to the
    found source's share of the bin.  Unlike zeroing each pair's correlation around the found delays
    (ManyEars C, ODAS), a pair in which another source has the same delay keeps that source; unlike
    projecting the steering vector out of the spectra, the bins where two steering vectors are parallel keep
    the other source too.  Removing the found source removes its side lobes with it.

    Parameters
    ----------
    cross : numpy.ndarray
        ``(3, P, T, Kb)`` float32: real part, imaginary part and magnitude of the pair cross-spectra
        (:func:`cross_spectra`); the first two are updated.
    u : numpy.ndarray
        ``(T, 3)`` directions found.
    energy : numpy.ndarray
        ``(T,)`` their energies.
    weight_mean : tuple of numpy.ndarray, optional
        :func:`mean_weights` of the magnitudes, if already computed.
    """
    cr, ci, mag = cross
    if weight_mean is None:
        weight_mean = mean_weights(mag)
    mean_mag, total = weight_mean
    m_count = tables.mics
    # microphone phases w u.p/c; a pair's is the difference, so only M (not P) sines and cosines are needed
    ph = (tables.mic_advances(u).T[:, :, None] * tables.omega[None, None, :]).astype(np.float32)
    cm, sm = np.cos(ph), np.sin(ph)                                     # (M, T, Kb)
    if compiled.clean(cross, cm, sm, weight_mean, energy, tables, EPS):   # the rest in C, the same bits
        return
    c = np.empty_like(cr)                                               # cos(w tau_ij), tau_ij = u.(p_j - p_i)/c
    s = np.empty_like(cr)                                               # sin(w tau_ij)
    c2, s2 = c.reshape(c.shape[0], -1), s.reshape(s.shape[0], -1)      # flat rows broadcast faster
    cm2, sm2 = cm.reshape(m_count, -1), sm.reshape(m_count, -1)
    # c = cos_i cos_j + sin_i sin_j and s = sin_j cos_i - cos_j sin_i (sums in either order: the same bits)
    pair_products(sm2, cm2, tables.pairs, c2, s2)
    prod = np.multiply(cr, c)
    prod -= ci * s
    steered = prod.mean(axis=0)                                         # (T, Kb)
    np.maximum(steered, 0, out=steered)
    scale = np.maximum(energy.astype(np.float32), 0)[:, None] * np.float32(mean_mag.shape[1])
    amp = mean_mag * (scale / np.maximum(total, np.float32(EPS)))
    np.minimum(steered, amp, out=amp)                                   # (T, Kb)
    cr -= np.multiply(c, amp, out=prod)
    ci += np.multiply(s, amp, out=prod)


def mean_weights(mag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over pairs of the ``(P, T, Kb)`` cross-spectrum magnitudes ``(T, Kb)``, and its sum over bins ``(T, 1)``.

    :func:`remove_source` never changes the magnitudes: one computation serves all Q searches of a batch.
    """
    mean = mag.mean(axis=0)
    return mean, mean.sum(axis=1, keepdims=True)


def probabilities(energy: np.ndarray, e_t: float, later: tuple[float, ...] = DEFAULT_PROBABILITIES) -> np.ndarray:
    """Eq 6: probability that each potential source is real.

    Parameters
    ----------
    energy : numpy.ndarray
        ``(T, Q)`` energies (only column 0 matters).
    e_t : float
        Energy threshold on the same scale.
    later : tuple of float
        Probabilities of q = 1, 2, ...; beyond them 0.01.
    """
    t, q = energy.shape
    if t == 1:   # one frame (live): the same float64 operations on Python floats, without the array calls
        v = max(float(energy[0, 0]), 0.0) / e_t
        floor = max(v, 1e-12)
        p0 = v * v / 2 if v <= 1 else 1 - 0.5 / (floor * floor)
        row = [p0] + [later[j - 1] if j - 1 < len(later) else LATER_PROBABILITY for j in range(1, q)]
        return np.array([row], dtype=np.float32)
    v = np.maximum(energy[:, 0].astype(np.float64), 0.0) / e_t
    p0 = np.where(v <= 1, v * v / 2, 1 - 0.5 / np.maximum(v, 1e-12) ** 2)
    out = np.empty((t, q), dtype=np.float32)
    out[:, 0] = p0
    for j in range(1, q):
        out[:, j] = later[j - 1] if j - 1 < len(later) else LATER_PROBABILITY
    return out


def srp_phat(spectra: np.ndarray, weights: np.ndarray | None, tables: SrpTables,
             detection: Detection = Detection(), grid: SearchGrid = SearchGrid(),
             smoother: CrossSpectrumSmoother | None = None, removal: str = "clean",
             reestimate: int = 0, reestimate_sources: int = 2, diffuse: np.ndarray | None = None) -> np.ndarray:
    """Q potential sources per frame.

    Parameters
    ----------
    spectra : numpy.ndarray
        ``(T, M, K)`` complex STFT frames.
    weights : numpy.ndarray or None
        ``(T, M, K)`` SNR weights zeta in [0, 1], or ``None``.
    tables : SrpTables
        From :func:`make_tables`.
    detection : Detection
        ``count`` (Q, sources searched one after another), ``e_t`` (energy threshold of eq 6, normalised
        scale) and the ``probabilities`` of eq 6.
    grid : SearchGrid
        How each search goes: ``candidates``, ``max_cells``, ``search`` (exhaustive or not), ``refine``
        (the grid itself is in ``tables``).
    smoother : CrossSpectrumSmoother, optional
        Averages the cross-spectra over frames (its state carries over from call to call).
    removal : {"clean", "projection"}
        How a source found is removed before the next search: :func:`remove_source`, or
        :func:`project_out` of its steering vector from the spectra (only without smoothing).
    reestimate : int
        Passes of :func:`reestimate_directions` after the Q searches (0: none; only with ``"clean"``).
    reestimate_sources : int
        How many of the first sources are re-estimated (the others are only removed).

    Returns
    -------
    numpy.ndarray
        ``(T, Q, 5)`` float32: x, y, z, energy, probability.
    """
    spectra = np.asarray(spectra)
    if spectra.ndim != 3 or spectra.shape[1] != tables.mics:
        raise ValueError(f"spectra must be (T, {tables.mics}, K), got {spectra.shape}")
    if removal not in ("clean", "projection"):
        raise ValueError(f"removal must be 'clean' or 'projection', got {removal!r}")
    if removal == "projection" and smoother is not None and smoother.alpha:
        raise ValueError("projection removes sources from the spectra of one frame: it needs no smoothing")
    count, e_t, later = detection.count, detection.e_t, tuple(detection.probabilities)
    candidates, max_cells, exhaustive, refine = grid.candidates, grid.max_cells, grid.exhaustive, grid.refine
    t = spectra.shape[0]
    out = np.zeros((t, count, 5), dtype=np.float32)
    if t == 0:
        return out
    # few frames (live): the whitening, the pair products, the smoothing and the diffuse removal in one C call
    cross = (compiled.front(spectra, weights, tables, smoother, diffuse, EPS, DIFFUSE_EPS)
             if t <= FEW_FRAMES and removal == "clean" else None)
    if cross is None:
        y = weighted_phat(spectra, weights, tables.bins)
        cross = cross_spectra(y, tables)
        if smoother is not None:
            smoother.process(cross)
        if diffuse is not None:
            remove_diffuse(cross, diffuse)
    weight_mean = mean_weights(cross[2]) if removal == "clean" and count > 1 else None
    relax = reestimate > 0 and removal == "clean" and count > 1 and reestimate_sources > 0
    original = cross[:2].copy() if relax else None
    for q in range(count):
        r = max_filter(correlations(cross[0], cross[1], tables), tables)
        u, e = search(r, tables, candidates, max_cells, exhaustive, refine)
        out[:, q, :3] = u
        out[:, q, 3] = e
        if q + 1 < count:
            if removal == "clean":
                remove_source(cross, u, e, tables, weight_mean)
            else:
                y = project_out(y, u, tables)
                cross = cross_spectra(y, tables)
    if relax:
        cross[:2] = original
        for _ in range(reestimate):
            reestimate_directions(cross, out, tables, weight_mean, min(reestimate_sources, count))
    out[:, :, 4] = probabilities(out[:, :, 3], e_t, later)
    return out


def reestimate_directions(cross: np.ndarray, found: np.ndarray, tables: SrpTables,
                          weight_mean: tuple[np.ndarray, np.ndarray], sources: int) -> None:
    """One pass of re-estimating each of the first sources with the others removed (RELAX), in place.

    A search finds the maximum of a map that still holds the sources not yet found: where two sources'
    delays are close in some pairs (on the cube, two talkers at elevations 0 and 5 degrees differ by 81 us
    in the four vertical pairs, a fraction of a correlation lobe below 4 kHz), the other's lobe shifts the
    peak towards it.  Here each source ``q < sources`` is refined again (:func:`_refine`, from its
    estimate) on the cross-spectra with the other re-estimated sources removed (:func:`remove_source`, at
    their current directions and energies; the later, weaker potentials are left in: removing them too
    measured no better on the hard scene and costs a removal each); its direction is replaced, its energy
    (hence its probability) is kept, so that detection does not change with it.

    Parameters
    ----------
    cross : numpy.ndarray
        ``(3, P, T, Kb)`` cross-spectra before any removal; left as they are.
    found : numpy.ndarray
        ``(T, Q, 5)`` potentials of the Q searches; the directions of the first ``sources`` are updated.
    weight_mean : tuple of numpy.ndarray
        :func:`mean_weights` of the magnitudes.
    sources : int
        Sources re-estimated.
    """
    work = np.empty_like(cross)
    work[2] = cross[2]
    for q in range(sources):
        work[:2] = cross[:2]
        for other in range(sources):
            if other != q:
                remove_source(work, found[:, other, :3].astype(np.float64), found[:, other, 3], tables,
                              weight_mean)
        r = max_filter(correlations(work[0], work[1], tables), tables)
        u, _ = _refine(r, found[:, q, :3].astype(np.float64), tables)
        found[:, q, :3] = u


class SrpPhat(Localizer):
    """Potential sources by steered-response power with a weighted phase transform (paper section 2.2).

    A coarse-to-fine search of a subdivided-icosahedron grid refined off the grid, Q sources one after
    another (each projected out before the next search), energies on a scale independent of the sample
    rate, frame length, band and array, and probabilities per eq 6.
    """

    cost = 6.3  # relative CPU per frame (flowears.stages), at 2562 points and Q 4

    position_sigma = Param(float, default=0.0, ge=0, unit="m",
                           doc="uncertainty of the microphone positions: max-filter each pair's correlation "
                               "over it (robust to geometry errors; costs sub-grid accuracy); 0: off")
    speed_sigma = Param(float, default=0.0, ge=0, unit="m/s",
                        doc="uncertainty of the speed of sound, for the same max filter; 0: off")
    smoothing = Param(float, default=0.03, ge=0, unit="s",
                      doc="time constant of the average of the cross-spectra over frames; 0: each frame alone")
    removal = Param(str, default="clean", choices=("clean", "projection"),
                    doc="how a source found is removed before the next search: subtract its fitted plane wave "
                        "from the cross-spectra, or project its steering vector out of the spectra (no smoothing)")

    reestimate = Param(int, default=0, ge=0, le=4,
                       doc="passes re-estimating each of the first sources with the others removed (RELAX); "
                           "0: off. Removes the pull of a simultaneous talker (removal 'clean' only)")
    reestimate_sources = Param(int, default=2, ge=1, le=16, doc="how many of the first sources are re-estimated")

    def check_params(self) -> list[tuple[str, str]]:
        if self.removal == "projection" and self.smoothing:
            return [("removal", f"'projection' works on single frames: set smoothing to 0 (it is "
                                f"{self.smoothing:g} s), or use removal 'clean'")]
        return []

    def derive(self, meta: StreamMeta) -> StreamMeta:
        super().derive(meta)
        if self.smoothing and meta.frame_rate is None:
            raise ParamProblems([("smoothing", "is a time, but the stream has no hop and sample rate: set it "
                                               "to 0 or connect a source that gives them")])
        return meta

    def start(self, ctx: RunContext) -> None:
        # the parameters were checked against the stream in derive, which the checker ran
        self.ctx = ctx
        meta = ctx.meta
        arr = array_for_run(self, ctx)
        try:
            self._tables = make_tables(arr.positions, meta.sample_rate, meta.frame_length, self.band, self.grid,
                                       self.near_field, self.speed_of_sound, self.position_sigma,
                                       self.speed_sigma)
        except ValueError as exc:
            raise BlockError(f"{self.type_name}: {exc}") from None
        self._normal = planar_normal(arr.positions)  # planar arrays: report the listening side only
        alpha = float(np.exp(-1.0 / (meta.frame_rate * self.smoothing))) if self.smoothing else 0.0
        self._smoother = CrossSpectrumSmoother(self._tables.pairs.shape[0], self._tables.bins.size, alpha)
        self._diffuse = (diffuse_coherence(self._tables.pair_vectors, self._tables.omega)
                         if self.diffuse_field.diffuse else None)

    def process(self, spectra: np.ndarray, weights: np.ndarray | None = None) -> dict[str, np.ndarray]:
        out = srp_phat(spectra, weights, self._tables, self.detection, self.grid, self._smoother, self.removal,
                       self.reestimate, self.reestimate_sources, self._diffuse)
        out = fold_to_side(out, self._normal)
        return {"potentials": out}


__all__ = ["SrpPhat", "SrpTables", "make_tables", "band_bins", "weighted_phat", "cross_spectra", "correlations",
           "cross_correlations", "CrossSpectrumSmoother", "search", "remove_source", "mean_weights", "project_out",
           "probabilities", "srp_phat", "pair_blocks", "pair_sum", "icosphere", "reestimate_directions"]
