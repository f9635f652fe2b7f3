"""Posterior probabilities of observation-to-track assignments (paper eqs 14-27), in the log domain.

Each potential source ``q`` is a false alarm (H0), a new source (H2) or one of the tracked sources
(H1).  With the factorised likelihood and prior of eqs 15-16, a joint assignment ``g`` weighs
``prod_q c[q, g(q)]``; a track takes at most one observation.  Writing ``b_q = c[q, H0] + c[q, H2]``
for the background of ``q`` and ``r[q, s] = c[q, s] / b_q``, the weight of ``g`` is
``prod_q b_q * prod_{matched (q, s)} r[q, s]``: the marginals of eqs 25-27 are those of the partial
matchings of a bipartite graph, weighted by ``r``.

Instead of the (S+2)^Q enumeration of the paper (which the C library cut short at the first conflict,
and which ODAS ran in full until it exploded at Q = 8), this module

1. works on logarithms only, so products of narrow likelihoods never underflow;
2. gates: pairings with ``r[q, s] < gate`` (negligible against the false-alarm and new-source
   hypotheses) are pruned, which splits observations and tracks into independent clusters;
3. for each cluster, enumerates its partial matchings exactly when there are few of them (a cached
   table, a handful of vectorised numpy operations), and otherwise runs an exact forward-backward
   recursion over subsets of the smaller side, ``O(n m 2^min(n, m))``; if that side is still larger
   than ``max_side``, the weakest pairings of that cluster are pruned first until it splits into
   clusters that fit.

Problems small enough to enumerate whole (at most ``enum_limit`` partial matchings, e.g. Q = 4
potentials and up to 8 tracks) skip the gating: weighing every matching exactly is then cheaper.

:func:`exhaustive_posteriors` is the plain enumeration of all (S+2)^Q assignments, kept as the
reference the fast path is tested against and as the baseline of ``benchmarks/bench_tracking.py``.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

NEG_INF = -np.inf
# the reductions behind ndarray.sum and .max, without their Python wrappers (same results)
_add, _max = np.add.reduce, np.maximum.reduce


def logsumexp(a: np.ndarray, axis: int | None = None) -> np.ndarray:
    """``log(sum(exp(a)))`` along ``axis``, exact for ``-inf`` entries (all ``-inf`` gives ``-inf``)."""
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    return np.squeeze(out, axis=axis) if axis is not None else out.reshape(())


def matching_count(n: int, m: int) -> int:
    """Number of partial matchings between ``n`` rows and ``m`` columns: ``sum_k C(n,k) C(m,k) k!``."""
    total, term = 0, 1
    for k in range(min(n, m) + 1):
        if k:
            term = term * (n - k + 1) * (m - k + 1) // k
        total += term
    return total


@lru_cache(maxsize=256)
def _small(n: int, m: int, limit: int) -> bool:
    return matching_count(n, m) <= limit


@lru_cache(maxsize=64)
def _matching_table(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """All partial matchings of ``n`` rows into ``m`` columns.

    Returns
    -------
    flat : numpy.ndarray
        ``(C, n)`` int, index of each row's choice in a row-major ``(n, m + 1)`` table whose last
        column means "unmatched".
    incidence : numpy.ndarray
        ``(C, n * m)`` float64, 1 where row ``i`` is matched to column ``j`` (index ``i * m + j``).
    """
    rows: list[tuple[int, ...]] = []

    def grow(prefix: tuple[int, ...], used: int) -> None:
        if len(prefix) == n:
            rows.append(prefix)
            return
        grow(prefix + (m,), used)
        for j in range(m):
            if not used >> j & 1:
                grow(prefix + (j,), used | 1 << j)

    grow((), 0)
    cols = np.array(rows, dtype=np.intp).reshape(len(rows), n)
    incidence = np.zeros((len(rows), n * m))
    r, i = np.nonzero(cols < m)
    incidence[r, i * m + cols[r, i]] = 1.0
    flat = np.arange(n)[None, :] * (m + 1) + cols
    return flat, incidence


def _enumerate(r: np.ndarray) -> np.ndarray:
    """Exact matching marginals by enumeration; ``r`` is ``(n, m)`` log ratios, returns ``(n, m)``."""
    n, m = r.shape
    flat, incidence = _matching_table(n, m)
    padded = np.zeros((n, m + 1))
    padded[:, :m] = r
    logw = _add(padded.ravel()[flat], axis=1)
    logw -= _max(logw)          # finite: the all-unmatched matching weighs exp(0)
    p = np.exp(logw)
    p /= _add(p)
    return (p @ incidence).reshape(n, m)


# A finite stand-in for log(0) in the subset recursion: sums of a few of them stay finite, exp() of
# anything near them is exactly 0, and no isfinite() checks are needed in the inner loop.
_LOG_ZERO = -1e30


@lru_cache(maxsize=32)
def _subset_tables(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    masks = np.arange(1 << m)
    bit = 1 << np.arange(m)
    has = (masks[None, :] & bit[:, None]) != 0          # (m, 2^m): column j is in the mask
    flip = masks[None, :] ^ bit[:, None]                 # mask with column j toggled
    pen_in = np.where(has, 0.0, _LOG_ZERO)              # 0 where j is in the mask
    pen_out = np.where(has, _LOG_ZERO, 0.0)             # 0 where j is not in the mask
    return flip, pen_in, pen_out


def _lse_rows(a: np.ndarray) -> np.ndarray:
    """log-sum-exp over axis 0 of finite values (``_LOG_ZERO`` for zero weights)."""
    mx = a.max(axis=0)
    return np.log(np.exp(a - mx).sum(axis=0)) + mx


def _subset_dp(r: np.ndarray) -> np.ndarray:
    """Exact matching marginals by forward-backward over subsets of the columns (``m`` small).

    ``fwd[i][mask]``: log weight of rows ``< i`` using exactly the columns of ``mask``;
    ``bwd[i][mask]``: log weight of rows ``>= i`` given the columns of ``mask`` are taken.
    """
    n, m = r.shape
    flip, pen_in, pen_out = _subset_tables(m)
    size = 1 << m
    r = np.maximum(r, _LOG_ZERO)
    fwd = np.full((n + 1, size), _LOG_ZERO)
    fwd[0, 0] = 0.0
    buf = np.empty((m + 1, size))
    for i in range(n):
        np.add(fwd[i][flip], pen_in, out=buf[:m])
        buf[:m] += r[i][:, None]
        buf[m] = fwd[i]
        fwd[i + 1] = _lse_rows(buf)
    bwd = np.zeros(size)
    out = np.empty((n, m))
    log_z = _lse_rows(fwd[n][:, None])[0]
    for i in range(n - 1, -1, -1):
        nxt = bwd[flip]
        nxt += pen_out                                    # (m, 2^m): rows > i after taking column j
        both = nxt + fwd[i][None, :]
        out[i] = np.exp(_lse_rows(both.T) + r[i] - log_z)
        np.add(nxt, r[i][:, None], out=buf[:m])
        buf[m] = bwd
        bwd = _lse_rows(buf)
    return out


def _components(keep: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Connected components (rows, cols) of the bipartite graph ``keep`` (rows without edges left out)."""
    n, m = keep.shape
    row_seen = np.zeros(n, bool)
    out = []
    for start in np.flatnonzero(keep.any(axis=1)):
        if row_seen[start]:
            continue
        rows = np.zeros(n, bool)
        rows[start] = True
        cols = np.zeros(m, bool)
        while True:
            new_cols = keep[rows].any(axis=0) & ~cols
            cols |= new_cols
            new_rows = keep[:, cols].any(axis=1) & ~rows
            if not new_rows.any() and not new_cols.any():
                break
            rows |= new_rows
        row_seen |= rows
        out.append((np.flatnonzero(rows), np.flatnonzero(cols)))
    return out


def _fits(n: int, m: int, enum_limit: int, max_side: int) -> bool:
    return _small(n, m, enum_limit) or min(n, m) <= max_side


def _cluster_marginals(r: np.ndarray, enum_limit: int, max_side: int) -> np.ndarray:
    """Marginals of one cluster of log ratios ``r`` (pruned entries ``-inf``)."""
    n, m = r.shape
    if _small(n, m, enum_limit):
        return _enumerate(r)
    if min(n, m) <= max_side:
        return _subset_dp(r) if m <= n else _subset_dp(r.T).T
    # Too dense even for the subset recursion: prune the weakest pairings first, with the lowest
    # threshold (binary search over the pair values) at which every remaining cluster fits.
    values = np.unique(r[np.isfinite(r)])

    def clusters(k: int) -> list[tuple[np.ndarray, np.ndarray]]:
        return _components(r > values[k])

    lo, hi = 0, values.size - 1          # keeping only r > values[-1] keeps nothing: always fits
    while lo < hi:
        mid = (lo + hi) // 2
        if all(_fits(rows.size, cols.size, enum_limit, max_side) for rows, cols in clusters(mid)):
            hi = mid
        else:
            lo = mid + 1
    out = np.zeros((n, m))
    sub = np.where(r > values[lo], r, NEG_INF)
    for rows, cols in clusters(lo):
        out[np.ix_(rows, cols)] = _cluster_marginals(sub[np.ix_(rows, cols)], enum_limit, max_side)
    return out


def assignment_posteriors(log_h0: np.ndarray, log_h2: np.ndarray, log_pair: np.ndarray, gate: float = 1e-6,
                          enum_limit: int = 4096, max_side: int = 10
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Posterior probability of each hypothesis for each observation (eqs 25-27).

    Parameters
    ----------
    log_h0, log_h2 : numpy.ndarray
        ``(Q,)`` log of ``c[q, H0] = (1 - P_q) P_false / 4 pi`` and ``c[q, H2] = P_q P_new / 4 pi``
        (eqs 17-18); ``logaddexp(log_h0, log_h2)`` must be finite.
    log_pair : numpy.ndarray
        ``(Q, S)`` log of ``c[q, s] = P_q P(Obs_s) p(O_q | s)``; ``-inf`` for impossible pairs.
    gate : float
        Pairings with ``c[q, s] < gate * (c[q, H0] + c[q, H2])`` are pruned (probability set to 0).
    enum_limit : int
        Clusters with at most this many partial matchings are enumerated; larger ones use the
        subset recursion.
    max_side : int
        Largest subset side of the recursion (``2^max_side`` states); denser clusters lose their
        weakest pairings until they fit.

    Returns
    -------
    p_pair : numpy.ndarray
        ``(Q, S)`` probability that observation ``q`` is track ``s`` (``P_s(q)``, eq 26).
    p_h0, p_h2 : numpy.ndarray
        ``(Q,)`` probability of a false alarm (eq 25) and of a new source (eq 27).
    """
    p_pair, p_bg, log_bg = _pair_posteriors(log_h0, log_h2, log_pair, gate, enum_limit, max_side)
    return p_pair, p_bg * np.exp(log_h0 - log_bg), p_bg * np.exp(log_h2 - log_bg)


def pair_and_new_posteriors(log_h0: np.ndarray, log_h2: np.ndarray, log_pair: np.ndarray, gate: float = 1e-6
                            ) -> tuple[np.ndarray, np.ndarray]:
    """``p_pair`` and ``p_h2`` of :func:`assignment_posteriors` (the same numbers), without ``p_h0``."""
    p_pair, p_bg, log_bg = _pair_posteriors(log_h0, log_h2, log_pair, gate, 4096, 10)
    return p_pair, p_bg * np.exp(log_h2 - log_bg)


def _pair_posteriors(log_h0: np.ndarray, log_h2: np.ndarray, log_pair: np.ndarray, gate: float, enum_limit: int,
                     max_side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``p_pair`` ``(Q, S)``, the background probability ``1 - sum_s p_pair`` ``(Q,)`` and ``log_bg`` ``(Q,)``."""
    q, s = log_pair.shape
    log_bg = np.logaddexp(log_h0, log_h2)
    r = log_pair - log_bg[:, None]
    if _small(q, s, enum_limit):
        # Few enough joint assignments to weigh them all exactly: cheaper than gating them.
        p_pair = _enumerate(r)
    else:
        log_gate = float(np.log(gate))
        keep = r > log_gate
        p_pair = np.zeros((q, s))
        r = np.where(keep, r, NEG_INF)
        for cr, cc in _components(keep):
            p_pair[np.ix_(cr, cc)] = _cluster_marginals(r[np.ix_(cr, cc)], enum_limit, max_side)
    # the clip to [0, 1] in floats (the same numbers as np.clip: 1 - x is never -0.0)
    p_bg = np.array([min(max(v, 0.0), 1.0) for v in (1.0 - _add(p_pair, axis=1)).tolist()])
    return p_pair, p_bg, log_bg


@lru_cache(maxsize=16)
def _all_assignments(q: int, s: int) -> np.ndarray:
    """Every g in {-2, -1, 0..s-1}^q with at most one observation per track, ``(C, q)`` int."""
    g = np.array(list(itertools.product(range(-2, s), repeat=q)), dtype=np.intp).reshape(-1, q)
    ok = np.ones(len(g), bool)
    for t in range(s):
        ok &= (g == t).sum(axis=1) <= 1
    return g[ok]


def exhaustive_posteriors(log_h0: np.ndarray, log_h2: np.ndarray, log_pair: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same posteriors by enumerating all (S+2)^Q assignments (reference and baseline; exponential)."""
    log_pair = np.asarray(log_pair, float)
    q, s = log_pair.shape
    g = _all_assignments(q, s)
    table = np.concatenate([np.asarray(log_h0, float)[:, None], np.asarray(log_h2, float)[:, None], log_pair],
                           axis=1)                                   # column 0: H0, 1: H2, 2+s: track s
    logw = table[np.arange(q), g + 2].sum(axis=1)
    p = np.exp(logw - logsumexp(logw))
    marg = np.stack([np.bincount(g[:, i] + 2, weights=p, minlength=s + 2) for i in range(q)])
    return marg[:, 2:], marg[:, 0], marg[:, 1]
