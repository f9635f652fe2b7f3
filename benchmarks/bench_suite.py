"""The standard graph on the randomized scene suites: the dev split (tune on it) and the test split (report on it).

Run::

    flowears simulate --suite dev -o scenes/dev --jobs 2       # once; cached by content
    flowears simulate --suite test -o scenes/test --jobs 2
    python benchmarks/bench_suite.py scenes/dev scenes/test -o out/suite [--graph G] [--workers 2]

Each split runs through ``flowears batch GRAPH SPLIT/suite.json -o OUT/<split>`` (resumable: a rerun redoes
only what is missing), then this script reads ``results.csv`` and each run's ``eval.json`` and prints, per
split and per scene class (``static``, ``moving``, ``crossing``, ``onoff``, ``many-talkers``,
``reverberant``, and each array), the scene count and the means of: detection, median localization error,
ids per talker (distinct track ids matched to a talker, 1 is ideal), the share of a talker's matched
time held by its main id, IDF1 (identity F1, docs/evaluate.md), ghost seconds (time of tracks matched to
no talker), SIR gain (scenes of two talkers or more: with one there is no interference), SDR gain
(against the reverberant image) and STOI of the separated audio, and its STOI gain over the reference
microphone.  ``--markdown FILE`` also writes the tables; ``--tables-only`` reads batch folders already
there.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COLUMNS = [  # (key of a scene's row, heading, format)
    ("detection_rate", "detection", "{:.2f}"),
    ("loc_error_median_deg", "median error (deg)", "{:.2f}"),
    ("ids_per_talker", "ids per talker", "{:.2f}"),
    ("main_id_share", "main id share", "{:.2f}"),
    ("idf1", "IDF1", "{:.2f}"),
    ("false_track_s", "ghost s", "{:.2f}"),
    ("siri_reverb_db", "SIR gain (dB)", "{:.1f}"),
    ("sdri_reverb_db", "SDR gain (dB)", "{:.1f}"),
    ("stoi", "STOI", "{:.2f}"),
    ("stoi_improvement", "STOI gain", "{:+.2f}"),
]


def identity(eval_json: Path) -> dict[str, float]:
    """Ids per talker and the main id's share of the talker's matched time, from a run's ``eval.json``;
    ``talkers``, their count."""
    try:
        sources = json.loads(eval_json.read_text()).get("sources", {})
    except (OSError, ValueError):
        return {}
    ids, shares = [], []
    for info in sources.values():
        matched = info.get("matched_ids") or {}
        if matched:
            ids.append(len(matched))
            shares.append(max(matched.values()) / sum(matched.values()))
    if not ids:
        return {"talkers": len(sources)}
    return {"ids_per_talker": sum(ids) / len(ids), "main_id_share": sum(shares) / len(shares),
            "talkers": len(sources)}


def scene_rows(batch_dir: Path) -> list[dict]:
    """One row per complete run of a batch folder: its labels, summary metrics and identity figures."""
    rows = []
    with (batch_dir / "results.csv").open() as f:
        for row in csv.DictReader(f):
            if row.get("status") != "complete":
                continue
            out = {"labels": row.get("labels", "").split()}
            for key, _, _ in COLUMNS:
                try:
                    out[key] = float(row[key]) if row.get(key) not in (None, "") else None
                except ValueError:
                    out[key] = None
            out.update(identity(Path(row["run_dir"]) / "eval.json"))
            if out.get("talkers", 0) < 2:   # SIR needs an interferer: with one talker it is not defined
                out["siri_reverb_db"] = None
            rows.append(out)
    return rows


def _mean(values: list) -> float | None:
    got = [v for v in values if v is not None and math.isfinite(v)]
    return sum(got) / len(got) if got else None


def table(split: str, rows: list[dict]) -> str:
    """The markdown table of one split: every scene, then each class."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        groups["all scenes"].append(row)
        for label in row["labels"]:
            groups[label].append(row)
    head = ["class", "scenes", *(h for _, h, _ in COLUMNS)]
    lines = [f"**{split}** ({len(rows)} scenes)", "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name in ["all scenes", *sorted(k for k in groups if k != "all scenes")]:
        cells = []
        for key, _, fmt in COLUMNS:
            m = _mean([r.get(key) for r in groups[name]])
            cells.append("—" if m is None else fmt.format(m))
        lines.append(f"| {name} | {len(groups[name])} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("splits", nargs="+", help="suite folders written by flowears simulate --suite")
    parser.add_argument("-o", "--out", required=True, help="folder of the batches (one per split)")
    parser.add_argument("--graph", default=str(ROOT / "graphs" / "manyears.yaml"))
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--markdown", help="also write the tables to this file")
    parser.add_argument("--tables-only", action="store_true",
                        help="only read the batch folders already in --out (no run)")
    ns, extra = parser.parse_known_args()   # the rest goes to flowears batch (-a, --set, --no-audio...)
    texts = []
    for split in map(Path, ns.splits):
        name = json.loads((split / "suite.json").read_text()).get("name", split.name)
        out = Path(ns.out) / name
        cmd = [sys.executable, "-m", "flowears.cli", "batch", ns.graph, str(split / "suite.json"), "-o", str(out),
               *(["--workers", str(ns.workers)] if ns.workers else []), *extra]
        if not ns.tables_only:
            print("$ " + " ".join(cmd[2:]), file=sys.stderr)
            done = subprocess.run(cmd)
            if done.returncode not in (0, 1):   # 1: some runs failed; they are rows of results.csv
                raise SystemExit(f"flowears batch exited with {done.returncode}")
        texts.append(table(name, scene_rows(out)))
    text = "\n".join(texts)
    print(text)
    if ns.markdown:
        Path(ns.markdown).write_text(text)


if __name__ == "__main__":
    main()
