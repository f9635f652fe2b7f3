"""Re-run only the tracker of finished suite runs on their recorded potentials, and score the tracks.

Localization does not depend on the tracker's parameters, so a sweep over them need not redo it: this
reads each run's ``potentials.jsonl`` (written by the standard graph), runs a tracking block on it exactly
as the graph would (same update interval, batch of 64 frames, seed), scores the tracks against the
scene's truth with ``flowears eval``'s matching, and prints the per-class means of a batch folder's scenes,
one table row per sweep point.  MOTA is the CLEAR MOT accuracy on the truth timeline,
``1 - (missed + ghost + id switches) / active``, all in truth frames; IDF1 the identity F1 of
``flowears eval`` (docs/evaluate.md), the figure a sweep maximises: MOTA prefers no output at all to a
track whose direction is off (a miss and a ghost at once), IDF1 does not.  It is the fast inner loop of
tuning on the dev split (a minute or two a point, where a ``flowears batch --sweep`` over the whole graph
takes ten times longer); the values it picks are then checked with ``benchmarks/bench_suite.py`` on the
full graph.

The potentials in ``potentials.jsonl`` are rounded to 6 decimals, so a replay with the graph's own
parameters gives tracks close to, not bit-equal to, the run's ``tracks.jsonl``.

Usage::

    python benchmarks/retrack.py out/suite/dev                          # the graph's tracker, per class
    python benchmarks/retrack.py out/suite/dev --set track.delete_time=0.5 \
        --sweep track.revive_time=0,3,6 --sweep track.new_threshold=0.1,0.3
    python benchmarks/retrack.py out/suite/dev --type track.ParticleFilter --jobs 2

``BATCH_DIR`` is a ``flowears batch`` folder (``results.csv``, ``runs/``) of a suite; ``--graph`` (default
``graphs/manyears.yaml``) gives the tracking block's type and parameters, ``--set`` and ``--sweep`` override
them (``track.NAME=VALUE``, YAML values).  ``loc.e_t`` may be set or swept too: the localizer's energy
threshold only maps the recorded energies to eq 6's probabilities, so a replay recomputes them (with the
default probabilities of q = 1, 2, 3...).
"""

from __future__ import annotations

import argparse
import csv
import functools
import itertools
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
KEYS = ["idf1", "mota", "detection_rate", "loc_error_median_deg", "ids_per_talker", "main_id_share", "false_track_s",
        "longest_false_track_s", "swaps"]
LOC_E_T = "loc.e_t"  # the one localizer parameter a replay can change: it only maps energies to probabilities
HEAD = ["IDF1", "MOTA", "det", "med°", "ids/t", "main", "ghost s", "longest", "swaps"]


def load_potentials(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(T,)`` frame times (s) and ``(T, Q, 5)`` potentials (x, y, z, energy, probability) of a run."""
    times, rows = [], []
    with path.open() as f:
        for line in f:
            d = json.loads(line)
            times.append(d["t"])
            rows.append([[p["x"], p["y"], p["z"], p["energy"], p["probability"]] for p in d["potentials"]])
    return np.asarray(times), np.asarray(rows, float)


def graph_tracker(graph: Path, block_id: str = "track") -> tuple[str, dict]:
    """The type and parameters of the tracking block of a graph file."""
    spec = yaml.safe_load(graph.read_text())["blocks"][block_id]
    params = {k: v for k, v in spec.items() if k != "type"}
    return spec["type"], params


@functools.cache
def _recorded(run_dir: Path) -> tuple[float, int, np.ndarray, np.ndarray]:
    """A run's sample rate, hop, frame times and potentials, read once per worker (every sweep point reuses
    them)."""
    info = json.loads((run_dir / "run.json").read_text())
    return (float(info["sample_rate"]), int(info["hop"]), *load_potentials(run_dir / "potentials.jsonl"))


@functools.cache
def _truth(path: Path):
    from flowears.evaluate.io import load_truth

    return load_truth(path)


def run_scene(job: tuple) -> dict:
    """Track one run's potentials with ``params`` and score the tracks (one scene's figures)."""
    run_dir, truth_path, type_name, params, labels = job
    from flowears.block import StreamMeta
    from flowears.evaluate.io import Tracks
    from flowears.evaluate.tracking import tracking_metrics
    from flowears.registry import resolve
    from flowears.testing import run_block

    rate, hop, times, pots = _recorded(run_dir)
    params = dict(params)
    e_t = params.pop(LOC_E_T, None)
    if e_t is not None:   # the localizer's threshold: eq 6's probabilities again from the recorded energies
        from flowears.blocks.loc.srp_phat import probabilities

        pots = pots.copy()
        pots[..., 4] = probabilities(pots[..., 3], float(e_t))
    block = resolve(type_name, ROOT)(**params)
    meta = StreamMeta(sample_rate=rate, hop=hop, frame_length=2 * hop)
    tracks = run_block(block, {"potentials": pots}, meta, batch=64, block_id="track")["tracks"]
    keep = tracks[..., 0] >= 0
    frame_idx, _ = np.nonzero(keep)
    entries = tracks[keep]
    xyz = entries[:, 1:4] / np.maximum(np.linalg.norm(entries[:, 1:4], axis=1, keepdims=True), 1e-12)
    tr = Tracks(frame_t=times, entry_frame=frame_idx, ids=entries[:, 0].astype(int), xyz=xyz,
                activity=entries[:, 4], period=hop / rate)
    truth = _truth(truth_path)
    metrics, _ = tracking_metrics(truth, tr)
    return scene_figures(metrics, labels, truth.frame_period)


def scene_figures(metrics: dict, labels: list[str], frame_period: float) -> dict:
    """The per-scene figures the tables average, from ``tracking_metrics``: the identity figures of
    ``flowears eval``'s summary, detection and median error as means over the talkers, and MOTA (an id switch
    counts one truth frame, ``frame_period`` s)."""
    from flowears.evaluate.core import summarize

    sources = metrics["sources"].values()
    summary = summarize(metrics)
    active = sum(src["active_s"] for src in sources)
    missed = sum(src["active_s"] - src["detected_s"] for src in sources)
    switches = summary["id_switches"] * frame_period
    mota = 1.0 - (missed + summary["false_track_s"] + switches) / active if active else None
    return {"labels": labels, "idf1": summary["idf1"], "mota": mota,
            "detection_rate": mean([src["detection_rate"] for src in sources if src["detection_rate"] is not None]),
            "loc_error_median_deg": mean([src["loc_error_median_deg"] for src in sources
                                          if src.get("loc_error_median_deg") is not None]),
            **{k: summary[k] for k in ("ids_per_talker", "main_id_share", "false_track_s", "longest_false_track_s",
                                       "swaps")}}


def mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def class_means(rows: list[dict], classes: list[str]) -> dict[str, dict[str, float | None]]:
    """Mean of each figure over the scenes of each class ('all' first)."""
    out = {}
    for cls in classes:
        sel = [r for r in rows if cls == "all" or cls in r["labels"]]
        out[cls] = {}
        for k in KEYS:
            v = [r[k] for r in sel if r[k] is not None]
            out[cls][k] = (sum(v) if k == "swaps" else sum(v) / len(v)) if v else None
        out[cls]["n"] = len(sel)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("batch_dir", type=Path)
    ap.add_argument("--graph", type=Path, default=ROOT / "graphs" / "manyears.yaml")
    ap.add_argument("--type", dest="type_name", help="tracking block type (default: the graph's)")
    ap.add_argument("--set", action="append", default=[], metavar="track.NAME=VALUE")
    ap.add_argument("--sweep", action="append", default=[], metavar="track.NAME=V1,V2")
    ap.add_argument("--classes", default="all,static,moving,crossing,onoff,many-talkers,reverberant")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--limit", type=int, help="only the first N scenes")
    ap.add_argument("--only", help="only the scenes with one of these labels (comma-separated, e.g. cube8)")
    ap.add_argument("--json", type=Path, help="also write every point's class means to this file")
    args = ap.parse_args(argv)

    type_name, params = graph_tracker(args.graph)
    type_name = args.type_name or type_name
    for item in args.set:
        key, _, value = item.partition("=")
        params[key if key == LOC_E_T else key.removeprefix("track.")] = yaml.safe_load(value)
    axes = []
    for item in args.sweep:
        key, _, values = item.partition("=")
        key = key if key == LOC_E_T else key.removeprefix("track.")
        axes.append([(key, yaml.safe_load(v)) for v in values.split(",")])
    points = [dict(p) for p in itertools.product(*axes)] if axes else [{}]

    scenes = []
    with (args.batch_dir / "results.csv").open() as f:
        for row in csv.DictReader(f):
            if row.get("status") == "complete":
                scenes.append((Path(row["run_dir"]), Path(row["input"]) / "truth.json", row["labels"].split()))
    if args.only:
        wanted = set(args.only.split(","))
        scenes = [sc for sc in scenes if wanted.intersection(sc[2])]
    scenes = scenes[: args.limit] if args.limit else scenes
    classes = args.classes.split(",")
    results = []
    print(f"{type_name} on {len(scenes)} scenes of {args.batch_dir}; base {params}", flush=True)
    with ProcessPoolExecutor(args.jobs) as pool:
        for point in points:
            p = {**params, **point}
            jobs = [(run, truth, type_name, p, labels) for run, truth, labels in scenes]
            rows = list(pool.map(run_scene, jobs, chunksize=4))
            means = class_means(rows, classes)
            results.append({"point": point, "means": means})
            label = " ".join(f"{k}={v}" for k, v in point.items()) or "graph"
            print(f"\n{label}")
            print(f"  {'class':<13}" + "".join(f"{h:>9}" for h in HEAD))
            for cls, m in means.items():
                cells = "".join(f"{'-' if m[k] is None else format(m[k], '.2f'):>9}" for k in KEYS)
                print(f"  {cls + ' (' + str(m['n']) + ')':<13}{cells}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=lambda v: None if v != v else v))
    return 0


if __name__ == "__main__":
    sys.exit(main())
