"""The grid search, off-grid refinement and source removal of :mod:`.srp_phat` in C (``_refine.c``), and the front
of a few frames' search (whitening, pair products, smoothing, diffuse removal: ``_front.c``), frame by frame.

At batch 1 (a live run) the numpy refinement is about 150 numpy calls on arrays of a few dozen values for
each of the Q sources (60 % of the localizer's time), and the coarse bounds, the branch and bound over the
fine points and the CLEAN removal a few dozen more each.  The C kernels are the same operations in the same
order (float64 for the refinement: :func:`srp_phat._refine_numpy` and the functions it calls; float32 for
:func:`srp_phat._coarse_bounds`, :func:`srp_phat._branch_and_bound` and :func:`srp_phat.remove_source`
after its ``cos``/``sin``; numpy's pairwise sums over the pairs as :func:`srp_phat.pair_sum` reproduces
them, and its sequential mean), built without fused multiply-adds or reassociation, so both paths give the
same bits (tests/blocks/loc compare them) and a frame's result never depends on the batch it came in.  The coarse
bounds are in C for a few frames only (numpy's frame-minor tables are faster from about 8 frames on: the
search picks by the batch's size, which the bits do not depend on); the order in which the cells are
visited (``argpartition`` and a stable ``argsort``, ties included) stays numpy's.

The library and why it is C: :mod:`flowears.blocks.native`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from flowears.blocks.native import address as _addr
from flowears.blocks.native import check as _check
from flowears.blocks.native import library

MAX_PAIRS = 128  # numpy sums more than 128 values by recursive halving, which the kernel does not reproduce


def _serving(tables: Any) -> tuple[Any, int] | tuple[None, None]:
    """The compiled library and the pair count, when the compiled path serves ``tables`` (``(None, None)``:
    not built, switched off, or more than ``MAX_PAIRS`` pairs)."""
    lib = library()
    p = tables.pairs.shape[0]
    return (lib, p) if lib is not None and p <= MAX_PAIRS else (None, None)


def available() -> bool:
    """Whether the refinement runs compiled (:func:`refine` does not return None for up to 128 pairs)."""
    return library() is not None


def refine(r: np.ndarray, u: np.ndarray, tables: Any, steps: int = 3) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`srp_phat._refine_numpy` compiled: refined ``(T, 3)`` directions and ``(T,)`` float32 energies.

    Parameters
    ----------
    r : numpy.ndarray
        ``(T, P, L)`` float32 correlations.
    u : numpy.ndarray
        ``(T, 3)`` starting directions (unit vectors).
    tables : SrpTables
        The search's tables (lag grid, pairs, steering model, grid spacing).
    steps : int
        Newton steps.

    Returns
    -------
    tuple of numpy.ndarray or None
        ``None`` when the compiled path is not available (not built, ``FLOWEARS_NATIVE=0``, or more than
        ``MAX_PAIRS`` microphone pairs): the caller then runs the numpy path.
    """
    lib, p = _serving(tables)
    if lib is None:
        return None
    r = np.ascontiguousarray(r, dtype=np.float32)
    u = np.ascontiguousarray(u, dtype=np.float64)
    t, _, lags = r.shape
    out_u, out_e = np.empty((t, 3)), np.empty(t, dtype=np.float32)
    if t == 0:
        return out_u, out_e
    near, cols, pairs, positions, centre, scalars = _static(tables)
    _check(lib.flowears_refine(_addr(r), t, p, lags, _addr(u), near, cols, pairs, positions, tables.mics,
                               centre, scalars, int(steps), _addr(out_u), _addr(out_e)))
    return out_u, out_e


def coarse_bounds(r: np.ndarray, tables: Any) -> np.ndarray | None:
    """:func:`srp_phat._coarse_bounds` compiled, frame by frame: ``(T, Gc)`` float32, or ``None`` (numpy path)."""
    lib, p = _serving(tables)
    if lib is None or tables.levels < 2:
        return None
    r = np.ascontiguousarray(r, dtype=np.float32)
    t, _, lags = r.shape
    a, b, which = _search_static(tables)[3:6]
    cells = tables.grid.coarse.size
    bound = np.empty((t, cells), dtype=np.float32)
    if t:
        _check(lib.flowears_coarse_bounds(_addr(r), t, p, lags, tables.levels, a, b,
                                          tables.coarse_windows[0].size, which, cells, _addr(bound)))
    return bound


def fine_search(r: np.ndarray, tables: Any, bound: np.ndarray, order: np.ndarray, candidates: int) -> np.ndarray | None:
    """The branch and bound of :func:`srp_phat.search` compiled: ``(T,)`` indices of the best fine points.

    ``bound`` ``(T, Gc)`` are the coarse cells' bounds, ``order`` ``(T, cap)`` the cells to visit by decreasing
    bound.  ``None``: the numpy path.
    """
    lib, p = _serving(tables)
    if lib is None:
        return None
    r = np.ascontiguousarray(r, dtype=np.float32)
    bound = np.ascontiguousarray(bound, dtype=np.float32)
    order = np.ascontiguousarray(order, dtype=np.int64)
    t, _, lags = r.shape
    index, frac, members = _search_static(tables)[:3]
    out = np.empty(t, dtype=np.int64)
    if t:
        _check(lib.flowears_fine_search(_addr(r), t, p, lags, _addr(bound), bound.shape[1],
                                        _addr(order), order.shape[1], int(candidates), index, frac, members,
                                        tables.grid.members.shape[1], _addr(out)))
    return out


def clean(cross: np.ndarray, cm: np.ndarray, sm: np.ndarray, weight_mean: tuple[np.ndarray, np.ndarray],
          energy: np.ndarray, tables: Any, eps: float) -> bool:
    """The rest of :func:`srp_phat.remove_source` after the microphones' cosines and sines, compiled, in place.

    ``cross`` is ``(3, P, T, Kb)`` float32 (its real and imaginary parts are updated), ``cm`` and ``sm`` the
    ``(M, T, Kb)`` float32 cosines and sines of the microphones' phases, ``weight_mean`` the mean weight
    ``(T, Kb)`` and its sum ``(T, 1)``, ``energy`` ``(T,)``.  False (nothing done) when the kernel is not
    available: the caller then runs the numpy path.
    """
    lib = library()
    if lib is None or not cross.flags.c_contiguous or cross.dtype != np.float32:
        return False
    _, p, t, kb = cross.shape
    cm = np.ascontiguousarray(cm, dtype=np.float32)
    sm = np.ascontiguousarray(sm, dtype=np.float32)
    mean_mag = np.ascontiguousarray(weight_mean[0], dtype=np.float32)
    total = np.ascontiguousarray(weight_mean[1], dtype=np.float32)
    energy = np.ascontiguousarray(energy, dtype=np.float32)
    if t:
        pairs = _static(tables)[2]
        _check(lib.flowears_clean(_addr(cross[0]), _addr(cross[1]), _addr(cm), _addr(sm),
                                  _addr(mean_mag), _addr(total), _addr(energy), pairs, p, t, kb,
                                  eps))
    return True


def front(spectra: np.ndarray, weights: np.ndarray | None, tables: Any, smoother: Any, diffuse: np.ndarray | None,
          eps: float, eps_diffuse: float) -> np.ndarray | None:
    """The front of :func:`srp_phat.srp_phat` compiled, frame by frame: :func:`srp_phat.weighted_phat`,
    :func:`srp_phat.cross_spectra`, ``smoother.process`` (its state updated) and :func:`diffuse.remove_diffuse`.

    Parameters
    ----------
    spectra : numpy.ndarray
        ``(T, M, K)`` complex64.
    weights : numpy.ndarray or None
        ``(T, M, K)`` float32 SNR weights, or None (plain PHAT).
    smoother : CrossSpectrumSmoother or None
    diffuse : numpy.ndarray or None
        ``(P, 1, Kb)`` diffuse coherence, or None.
    eps, eps_diffuse : float
        :data:`srp_phat.EPS` and :data:`diffuse.EPS`.

    Returns
    -------
    numpy.ndarray or None
        ``(3, P, T, Kb)`` float32 cross-spectra as :func:`srp_phat.cross_spectra` gives them after the smoothing
        and the diffuse removal; None (nothing done) when the kernel is not available or the inputs are not of
        its types (complex64 spectra, float32 weights, a band of consecutive bins): the caller runs numpy's.
    """
    lib = library()
    bins = tables.bins
    b0, kb = int(bins[0]), int(bins.size)
    if (lib is None or spectra.dtype != np.complex64 or not spectra.flags.c_contiguous or kb != bins[-1] - b0 + 1
            or (weights is not None and (weights.dtype != np.float32 or not weights.flags.c_contiguous
                                         or weights.shape != spectra.shape))):
        return None
    t, m, k = spectra.shape
    p = tables.pairs.shape[0]
    cross = np.empty((3, p, t, kb), dtype=np.float32)
    if not t:
        return cross
    state, a, b = 0, 0.0, 0.0
    if smoother is not None and smoother.alpha:
        smoother.state = np.ascontiguousarray(smoother.state, dtype=np.float32)   # no copy: it always is
        state, a, b = _addr(smoother.state), float(np.float32(smoother.alpha)), float(np.float32(1.0 - smoother.alpha))
    gamma = 0
    if diffuse is not None:   # (P, 1, Kb), made once per run: contiguous already, so no copy
        diffuse = np.ascontiguousarray(diffuse, dtype=np.float32)
        gamma = _addr(diffuse)
    pairs = _static(tables)[2]
    _check(lib.flowears_srp_front(_addr(spectra), 0 if weights is None else _addr(weights), t, m, k, b0, kb, pairs, p,
                                  float(np.float32(eps)), state, a, b, gamma, float(np.float32(eps_diffuse)),
                                  _addr(cross)))
    return cross


def _search_static(tables: Any) -> tuple:
    """Addresses of the search's tables, contiguous and of the kernels' types (cached on the tables): the cells'
    members' lag indices and fractions, the members, and the coarse windows (a, b, which)."""
    got = tables.__dict__.get("_native_search")
    if got is None:
        a, b, which = tables.coarse_windows
        arrays = tuple(np.ascontiguousarray(x, dtype=dt) for x, dt in (
            (tables.cell_index, np.int64), (tables.cell_frac, np.float32), (tables.grid.members, np.int64),
            (a, np.int64), (b, np.int64), (which, np.int64)))
        got = (*(_addr(x) for x in arrays), arrays)
        object.__setattr__(tables, "_native_search", got)
    return got


def _static(tables: Any) -> tuple:
    """The kernel's arguments that depend on the tables only, computed once per tables (cached on them).

    Near field or not, then the addresses of: ``(3, P)`` pair vectors, ``(P, 2)`` pairs, ``(M, 3)``
    positions, ``(3,)`` centre, and the scalars lag0, step, 1 / step, 1 / step^2, step^2, distance and
    grid spacing, computed in Python as the numpy path has them.  The arrays are kept with the addresses.
    """
    got = tables.__dict__.get("_native")
    if got is None:
        near = tables.distance is not None
        step = float(tables.lag_step)
        arrays = (np.ascontiguousarray(tables.pair_columns[:, :, 0], dtype=np.float64),
                  np.ascontiguousarray(tables.pairs, dtype=np.int64),
                  np.ascontiguousarray(tables.positions, dtype=np.float64),
                  np.ascontiguousarray(tables.centre if tables.centre is not None else np.zeros(3), dtype=np.float64),
                  np.array([tables.lag0, step, 1.0 / step, 1.0 / step ** 2, step ** 2,
                            float(tables.distance) if near else 0.0, tables.grid.fine.spacing]))
        got = (int(near), *(_addr(a) for a in arrays), arrays)
        object.__setattr__(tables, "_native", got)
    return got[:6]


__all__ = ["refine", "coarse_bounds", "fine_search", "clean", "front", "available", "MAX_PAIRS"]
