"""``evaluate(run_dir, truth)``: every metric of a run against a simulated scene's ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flowears.evaluate.io import Truth, load_tracks, load_truth
from flowears.evaluate.separation import separation_metrics
from flowears.evaluate.tracking import tracking_metrics

#: Per-source metrics summarised as a mean (``name``) and a worst value (``worst_name``), with the sense of
#: "worse": +1 when larger is worse, -1 when smaller is worse.
_TRACK_KEYS = {"detection_rate": -1, "loc_error_mean_deg": +1, "loc_error_median_deg": +1,
               "loc_error_p95_deg": +1, "onset_latency_s": +1}
_SEP_KEYS = {"sdri_reverb_db": -1, "siri_reverb_db": -1, "sdri_direct_db": -1, "siri_direct_db": -1,
             "sdr_reverb_db": -1, "sir_reverb_db": -1, "sdr_direct_db": -1, "sir_direct_db": -1,
             "stoi": -1, "stoi_improvement": -1}


def _mean_worst(values: list, sense: int) -> tuple[float | None, float | None]:
    """Mean and worst of per-source values; a missing value (never detected) makes the worst ``None``...

    ...except for latencies, where a source never detected has an infinite latency.
    """
    if not values:
        return None, None
    known = [v for v in values if v is not None]
    mean = float(np.mean(known)) if known else None
    if len(known) < len(values):
        return mean, (float("inf") if sense > 0 else None)
    return mean, float(max(known) if sense > 0 else min(known))


def summarize(metrics: dict) -> dict:
    """Scene-level numbers (the keys :func:`flowears.evaluate.regression.require` bounds).

    Pooled over all sources: ``detection_rate`` (matched active samples / active samples) and the
    localization error statistics over all matched pairs; sums: ``false_track_s``, ``id_switches``,
    ``swaps``; per-source mean and ``worst_`` value of the others.
    """
    src = metrics["sources"]
    tr = metrics.get("_matching")
    s: dict = {}
    n_act = sum(v["active_s"] for v in src.values())
    s["detection_rate"] = (sum(v["detected_s"] for v in src.values()) / n_act) if n_act else None
    _, s["worst_detection_rate"] = _mean_worst([v["detection_rate"] for v in src.values()], -1)
    if tr is not None:
        err = tr.match_err[~np.isnan(tr.match_err)]
        s["loc_error_mean_deg"] = float(err.mean()) if err.size else None
        s["loc_error_median_deg"] = float(np.median(err)) if err.size else None
        s["loc_error_p95_deg"] = float(np.percentile(err, 95)) if err.size else None
    for k in ("loc_error_median_deg", "loc_error_p95_deg"):
        _, s[f"worst_{k}"] = _mean_worst([v[k] for v in src.values()], +1)
    latencies = [v["onset_latency_s"] for v in src.values()]
    s["onset_latency_s"], s["worst_onset_latency_s"] = _mean_worst(latencies, +1)
    s["false_track_s"] = metrics["false_tracks"]["false_track_s"]
    s["longest_false_track_s"] = metrics["false_tracks"]["longest_false_track_s"]
    s["id_switches"] = sum(v["id_switches"] for v in src.values())
    # identity: how many ids each talker was matched to, and the share of its matched time its main id holds
    ids = [len(v["matched_ids"]) if v.get("matched_ids") else None for v in src.values()]
    shares = [max(v["matched_ids"].values()) / sum(v["matched_ids"].values()) if v.get("matched_ids") else None
              for v in src.values()]
    s["ids_per_talker"], s["worst_ids_per_talker"] = _mean_worst(ids, +1)
    s["main_id_share"], s["worst_main_id_share"] = _mean_worst(shares, -1)
    for k in ("idf1", "idp", "idr"):
        s[k] = (metrics.get("identity") or {}).get(k)
    s["crossings"] = len(metrics["crossings"])
    s["swaps"] = sum(1 for c in metrics["crossings"] if c["swapped"])
    s["undecided_crossings"] = sum(1 for c in metrics["crossings"] if c["swapped"] is None)
    s["tracks"] = len(metrics["track_ids"])
    s["sources"] = len(src)
    sep = metrics.get("separation") or {}
    for out, prefix in (("separated", ""), ("postfiltered", "post_")):
        for k, sense in _SEP_KEYS.items():
            vals = [sep[n][out].get(k) if n in sep and out in sep[n] else None for n in src]
            s[f"{prefix}{k}"], s[f"{prefix}worst_{k}"] = _mean_worst(vals, sense)
    wer = metrics.get("wer") or {}
    if wer:
        for out, prefix in (("separated", ""), ("postfiltered", "post_"), ("mixture", "mixture_"),
                            ("dry", "dry_")):
            vals = [wer[n][out]["wer"] if n in wer and out in wer[n] else None for n in src]
            s[f"{prefix}wer"], s[f"{prefix}worst_wer"] = _mean_worst(vals, +1)
    return s


def evaluate(run_dir: str | Path, truth: str | Path | dict | Truth, *, gate_deg: float = 10.0,
             crossing_deg: float = 20.0, min_activity: float = 0.0, audio: bool = True, wer: bool = False,
             excerpt_s: float = 4.0, lead: int = 128) -> dict:
    """Evaluate a run against the ground truth of its scene.

    Parameters
    ----------
    run_dir : str or pathlib.Path
        What a graph wrote: ``tracks.jsonl``, and ``separated/``, ``postfiltered/`` for the audio scores.
    truth : str, pathlib.Path, dict or Truth
        The scene's ``truth.json`` (or its folder, its parsed content, or a loaded :class:`Truth`).
    gate_deg : float
        A track farther than this from a source (great circle, degrees) is not that source's.
    crossing_deg : float
        Two sources closer than this make a crossing episode.
    min_activity : float
        Ignore tracks whose activity is below this.
    audio : bool
        Score separated audio (SDR, SIR, STOI).
    wer : bool
        Also word error rates with pocketsphinx (a note explains when it is not installed).
    excerpt_s : float
        Seconds of audio scored per source (0: all).
    lead : int
        Samples by which an output may lead the reference microphone in the SDR projection.

    Returns
    -------
    dict
        ``summary`` (scene level), ``sources`` (per source), ``false_tracks``, ``crossings``, ``track_ids``,
        ``separation``, ``wer``, ``notes`` and ``settings``; every key is defined in docs/evaluate.md.
        JSON-serialisable.
    """
    run_dir = Path(run_dir)
    tr = truth if isinstance(truth, Truth) else load_truth(truth)
    tracks = load_tracks(run_dir)
    metrics, matching = tracking_metrics(tr, tracks, gate_deg, crossing_deg, min_activity)
    notes: list[str] = []
    if tracks.frame_t.size and tr.t.size:
        late = tr.t[-1] - tracks.frame_t[-1]
        if late > 1.0:
            notes.append(f"{run_dir / 'tracks.jsonl'}: ends {late:.1f} s before the truth; "
                         "the missing time counts as undetected")
    mapping = {j: metrics["sources"][src.name]["track_id"] for j, src in enumerate(tr.sources)
               if metrics["sources"][src.name]["track_id"] is not None}
    metrics["separation"] = {}
    if audio:
        metrics["separation"], n = separation_metrics(tr, run_dir, mapping, excerpt_s=excerpt_s, lead=lead,
                                                      frame_ids=matching.match_id)
        notes += n
    metrics["wer"] = {}
    if wer:
        from flowears.evaluate.wer import wer_metrics

        metrics["wer"], n = wer_metrics(tr, run_dir, mapping)
        notes += n
    metrics["_matching"] = matching
    summary = summarize(metrics)
    del metrics["_matching"]
    out = {"summary": summary, **metrics, "notes": notes,
           "run_dir": str(run_dir), "truth": str(tr.path) if tr.path else None,
           "settings": {"gate_deg": gate_deg, "crossing_deg": crossing_deg, "min_activity": min_activity,
                        "excerpt_s": excerpt_s, "lead_samples": lead, "frame_period_s": tr.frame_period}}
    return _jsonable(out)


def _jsonable(x):
    """Plain Python types (JSON keys as strings, inf kept as float: json writes Infinity)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x
