"""Localization and tracking metrics: tracks matched to true sources frame by frame.

Every truth sample (every ``frame_period`` s) is paired with the run's frame nearest in time; in each such
frame, the active true sources and the tracks are assigned one to one (Hungarian algorithm on the
great-circle distance, pairs farther than the gate discarded, each source's previous track preferred
among equally many pairs). The metrics are defined in docs/evaluate.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from flowears.evaluate.geometry import azimuth_deg, elevation_deg, great_circle_deg, wrap_deg
from flowears.evaluate.io import Tracks, Truth

#: Costs that make the assignment lexicographic: first as many in-gate pairs as possible, then as many
#: sources as possible keep the track they had last (as in the CLEAR MOT metrics, so that two tracks both
#: within the gate of two close sources do not count a switch every frame), then the least total distance.
_OUT_OF_GATE = 1e7
_CHANGE = 1e4


@dataclass
class Matching:
    """Per-frame result of assigning tracks to true sources.

    Attributes
    ----------
    frame_of : numpy.ndarray
        ``(K,)`` index of the run frame nearest each truth sample, -1 when no frame is near enough.
    match_id : numpy.ndarray
        ``(J, K)`` id of the track matched to each active source, -1 when none.
    match_err : numpy.ndarray
        ``(J, K)`` great-circle degrees between the source and its matched track, NaN when unmatched.
    match_xyz : numpy.ndarray
        ``(J, K, 3)`` direction of the matched track (NaN when unmatched).
    false_k, false_id : numpy.ndarray
        ``(F,)`` truth sample index and track id of every track farther than the gate from every source.
    present : list of numpy.ndarray
        Per truth sample, the ids of the tracks considered there.
    """

    frame_of: np.ndarray
    match_id: np.ndarray
    match_err: np.ndarray
    match_xyz: np.ndarray
    false_k: np.ndarray
    false_id: np.ndarray
    present: list[np.ndarray]


def nearest_frames(t: np.ndarray, frame_t: np.ndarray, tolerance: float) -> np.ndarray:
    """Index of the frame nearest each time, -1 where the nearest is farther than ``tolerance`` s.

    Parameters
    ----------
    t : numpy.ndarray
        ``(K,)`` seconds.
    frame_t : numpy.ndarray
        ``(L,)`` seconds, increasing.
    """
    if frame_t.size == 0:
        return np.full(t.shape, -1, int)
    hi = np.clip(np.searchsorted(frame_t, t), 1, max(frame_t.size - 1, 1))
    lo = hi - 1
    if frame_t.size == 1:
        idx = np.zeros(t.shape, int)
    else:
        idx = np.where(np.abs(frame_t[hi] - t) < np.abs(t - frame_t[lo]), hi, lo)
    idx[np.abs(frame_t[idx] - t) > tolerance + 1e-9] = -1
    return idx


def match_tracks(truth: Truth, tracks: Tracks, gate_deg: float = 10.0, min_activity: float = 0.0) -> Matching:
    """Assign tracks to active true sources in every truth sample (one to one, gated).

    Parameters
    ----------
    truth : Truth
        ``J`` sources on ``K`` samples.
    tracks : Tracks
        The run's tracks.
    gate_deg : float
        Largest great-circle distance, degrees, at which a track counts as the source's.
    min_activity : float
        Tracks whose activity is below this are ignored (0: every track counts).
    """
    dirs, active = truth.directions, truth.active
    n_src, n_k = active.shape
    tol = 0.5 * tracks.period + 0.5 * truth.frame_period
    frame_of = nearest_frames(truth.t, tracks.frame_t, tol)
    # entries of each run frame: entry_frame is sorted, so frame l owns [start[l], start[l+1])
    start = np.searchsorted(tracks.entry_frame, np.arange(tracks.frame_t.size + 1))
    keep = tracks.activity >= min_activity
    match_id = np.full((n_src, n_k), -1, int)
    match_err = np.full((n_src, n_k), np.nan)
    match_xyz = np.full((n_src, n_k, 3), np.nan)
    false_k: list[int] = []
    false_id: list[int] = []
    present: list[np.ndarray] = []
    empty = np.zeros(0, int)
    last = np.full(n_src, -1, int)  # id each source was matched to last
    for k in range(n_k):
        lf = frame_of[k]
        if lf < 0:
            present.append(empty)
            continue
        rows = np.arange(start[lf], start[lf + 1])
        rows = rows[keep[rows]]
        present.append(tracks.ids[rows])
        if rows.size == 0:
            continue
        dist = great_circle_deg(dirs[:, k, None, :], tracks.xyz[None, rows, :])  # (J, entries)
        # a false track is far from every source, speaking or not
        far = np.all(dist > gate_deg, axis=0) if n_src else np.ones(rows.size, bool)
        false_k.extend([k] * int(far.sum()))
        false_id.extend(tracks.ids[rows[far]].tolist())
        act = np.flatnonzero(active[:, k])
        if act.size == 0:
            continue
        d = dist[act]
        change = tracks.ids[rows][None, :] != last[act][:, None]
        cost = np.where(d <= gate_deg, d + _CHANGE * change, _OUT_OF_GATE)
        r, c = linear_sum_assignment(cost)
        ok = d[r, c] <= gate_deg
        for j, e in zip(act[r[ok]], c[ok], strict=True):
            match_id[j, k] = last[j] = tracks.ids[rows[e]]
            match_err[j, k] = dist[j, e]
            match_xyz[j, k] = tracks.xyz[rows[e]]
    return Matching(frame_of, match_id, match_err, match_xyz, np.asarray(false_k, int),
                    np.asarray(false_id, int), present)


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index pairs of the runs of True in a 1-D bool array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _most_common(ids: np.ndarray) -> int | None:
    ids = ids[ids >= 0]
    if ids.size == 0:
        return None
    vals, counts = np.unique(ids, return_counts=True)
    return int(vals[np.argmax(counts)])  # ties: the smallest id


def _stats(err: np.ndarray) -> dict[str, float | None]:
    if err.size == 0:
        return {"loc_error_mean_deg": None, "loc_error_median_deg": None, "loc_error_p95_deg": None}
    return {"loc_error_mean_deg": float(np.mean(err)), "loc_error_median_deg": float(np.median(err)),
            "loc_error_p95_deg": float(np.percentile(err, 95))}


def source_track_map(truth: Truth, m: Matching) -> dict[int, int]:
    """One-to-one map from source index to the track id matched to it most.

    The assignment maximises the total number of matched frames (Hungarian on the source x id count
    matrix), so two sources never share one separated signal; a source never matched is left out.
    """
    ids = np.unique(m.match_id[m.match_id >= 0])
    if ids.size == 0:
        return {}
    counts = np.stack([(m.match_id == i).sum(axis=1) for i in ids], axis=1)  # (J, n_ids)
    r, c = linear_sum_assignment(-counts)
    return {int(j): int(ids[i]) for j, i in zip(r, c, strict=True) if counts[j, i] > 0}


def crossings(truth: Truth, m: Matching, crossing_deg: float = 20.0) -> list[dict]:
    """Close approaches of two sources and whether their track ids survive them.

    An episode is a run of truth samples where two sources are closer than ``crossing_deg``; its
    crossing time is where they are closest. Before/after windows run from the neighbouring episodes of
    the same pair (or the ends of the scene) to the episode's edges, so the ambiguous close approach
    itself takes no part in the vote. In each window, each source's id is the one matched to it most.
    """
    dirs = truth.directions
    out: list[dict] = []
    n_src, n_k = truth.active.shape
    for a in range(n_src):
        for b in range(a + 1, n_src):
            sep = great_circle_deg(dirs[a], dirs[b])
            episodes = _segments(sep < crossing_deg)
            for i, (s, e) in enumerate(episodes):
                kc = s + int(np.argmin(sep[s:e]))
                before = slice(episodes[i - 1][1] if i > 0 else 0, s)
                after = slice(e, episodes[i + 1][0] if i + 1 < len(episodes) else n_k)
                ids = {}
                for tag, win in (("before", before), ("after", after)):
                    ids[tag] = {truth.sources[x].name: _most_common(m.match_id[x, win]) for x in (a, b)}
                na, nb = truth.sources[a].name, truth.sources[b].name
                ba, bb, aa, ab = ids["before"][na], ids["before"][nb], ids["after"][na], ids["after"][nb]
                known = None not in (ba, bb, aa, ab)
                swapped = bool(known and ba != bb and ba == ab and bb == aa)
                out.append({
                    "sources": [na, nb],
                    "t": float(truth.t[kc]),
                    "min_separation_deg": float(sep[kc]),
                    "ids_before": ids["before"],
                    "ids_after": ids["after"],
                    "kept": {na: (ba == aa) if None not in (ba, aa) else None,
                             nb: (bb == ab) if None not in (bb, ab) else None},
                    "swapped": swapped if known else None,
                })
    return out


def tracking_metrics(truth: Truth, tracks: Tracks, gate_deg: float = 10.0, crossing_deg: float = 20.0,
                     min_activity: float = 0.0) -> tuple[dict, Matching]:
    """All localization and tracking metrics of a run.

    Returns
    -------
    metrics : dict
        ``{"sources": {name: {...}}, "false_tracks": {...}, "crossings": [...], "track_ids": [...]}``;
        keys as documented in docs/evaluate.md.
    matching : Matching
        The per-frame assignment the metrics come from.
    """
    m = match_tracks(truth, tracks, gate_deg, min_activity)
    dt = truth.frame_period
    t = truth.t
    mapping = source_track_map(truth, m)
    per_source: dict[str, dict] = {}
    for j, src in enumerate(truth.sources):
        act = src.active
        matched = m.match_id[j] >= 0
        n_act = int(act.sum())
        err = m.match_err[j, matched]
        res: dict = {
            "active_s": n_act * dt,
            "detected_s": int(matched.sum()) * dt,
            "detection_rate": float(matched.sum() / n_act) if n_act else None,
        }
        res.update(_stats(err))
        if err.size:
            txyz = m.match_xyz[j, matched]
            sxyz = src.direction[matched]
            res["azimuth_bias_deg"] = float(np.mean(wrap_deg(azimuth_deg(txyz) - azimuth_deg(sxyz))))
            res["elevation_bias_deg"] = float(np.mean(elevation_deg(txyz) - elevation_deg(sxyz)))
        else:
            res["azimuth_bias_deg"] = res["elevation_bias_deg"] = None
        segs = _segments(act)
        seg_lat: list[float | None] = []
        for s, e in segs:
            hit = np.flatnonzero(matched[s:e])
            seg_lat.append(float(t[s + hit[0]] - t[s]) if hit.size else None)
        if segs:
            later = np.flatnonzero(matched[segs[0][0]:])
            res["onset_latency_s"] = float(t[segs[0][0] + later[0]] - t[segs[0][0]]) if later.size else None
        else:
            res["onset_latency_s"] = None
        res["segment_latency_s"] = seg_lat
        res["missed_segments"] = sum(v is None for v in seg_lat)
        seq = m.match_id[j, matched]
        res["id_switches"] = int(np.count_nonzero(seq[1:] != seq[:-1]))
        vals, counts = np.unique(seq, return_counts=True)
        res["matched_ids"] = {int(v): round(int(c) * dt, 6) for v, c in zip(vals, counts, strict=True)}
        res["track_id"] = mapping.get(j)
        per_source[src.name] = res
    # false tracks: per id, total time and longest unbroken run of false samples
    by_id: dict[int, dict] = {}
    for tid in np.unique(m.false_id):
        ks = np.sort(m.false_k[m.false_id == tid])
        breaks = np.flatnonzero(np.diff(ks) > 1)
        runs = np.diff(np.concatenate([[0], breaks + 1, [ks.size]]))
        by_id[int(tid)] = {"false_s": ks.size * dt, "longest_s": int(runs.max()) * dt}
    false = {
        "false_track_s": m.false_k.size * dt,
        "longest_false_track_s": max((v["longest_s"] for v in by_id.values()), default=0.0),
        "by_id": by_id,
    }
    all_ids = sorted({int(i) for p in m.present for i in p})
    metrics = {"sources": per_source, "false_tracks": false, "crossings": crossings(truth, m, crossing_deg),
               "track_ids": all_ids, "identity": identity_scores(per_source, m, dt)}
    return metrics, m


def identity_scores(per_source: dict[str, dict], m: Matching, dt: float) -> dict[str, float | None]:
    """IDF1 (Ristani et al. 2016): identity precision and recall under the best one-to-one id-talker mapping.

    Each talker is paired with at most one track id and each id with at most one talker, for the whole
    scene, so as to maximise the time they are matched (``matched_ids``); that time is ``idtp_s``.
    ``idf1 = 2 idtp / (active + tracked)``, where ``active`` is the talkers' active time and ``tracked``
    the time of every track present (matched or not): a talker split over two ids, or a ghost track,
    lowers it, and so does silence (an output with no track scores 0, not better than a wrong one).
    """
    names = list(per_source)
    ids = sorted({i for v in per_source.values() for i in (v.get("matched_ids") or {})})
    active = sum(v["active_s"] for v in per_source.values())
    tracked = sum(p.size for p in m.present) * dt
    idtp = 0.0
    if names and ids:
        overlap = np.array([[per_source[n].get("matched_ids", {}).get(i, 0.0) for i in ids] for n in names])
        r, c = linear_sum_assignment(-overlap)
        idtp = float(overlap[r, c].sum())
    total = active + tracked
    return {"idtp_s": idtp, "tracked_s": tracked,
            "idf1": 2.0 * idtp / total if total > 0 else None,
            "idp": idtp / tracked if tracked > 0 else None,
            "idr": idtp / active if active > 0 else None}
