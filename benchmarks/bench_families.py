"""Every method family member in the standard graph, side by side on the five scenes: accuracy and cost.

Run: ``python benchmarks/bench_families.py [--scenes static moving_a ...] [--no-audio] [--markdown FILE]``.

Each configuration is ``graphs/manyears.yaml`` with one block's ``type:`` swapped (the one-line edit of
:func:`flowears.testing.swap_type`; nothing else changes), so a row differs from the standard graph's in one
method only: every localizer (SrpPhat, Music sevd / gevd / gsvd) with the graph's tracker and separator,
every tracker with the graph's localizer and separator, every separator with the graph's localizer and
tracker.  Those are the combinations that make sense to compare: the families do not interact beyond their
ports, and the full product (24 configurations) would mostly repeat these rows at five times the cost.

For each configuration and scene it simulates the scene (cached), runs the graph in one process, scores it
with ``flowears eval`` (with the separation metrics unless ``--no-audio``), and times each block (CPU-side
wall time inside the block, ``RunResult.profile``).  It prints, and with ``--markdown`` writes, two tables:
accuracy per configuration (mean over the scenes, and the worst scene) and milliseconds per frame of the
swapped block next to the whole graph's real-time factor.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GRAPH = ROOT / "graphs" / "manyears.yaml"
SCENES = ("static", "moving_a", "moving_b", "four_sources", "hard")

CONFIGS = [  # (label, block swapped, type, extra parameter line); the first is the graph as shipped
    ("standard (SrpPhat, Kalman, Gss)", None, None, None),
    ("loc.Music sevd", "loc", "loc.Music", "method: sevd"),
    ("loc.Music gevd", "loc", "loc.Music", "method: gevd"),
    ("loc.Music gsvd", "loc", "loc.Music", "method: gsvd"),
    ("track.ParticleFilter", "track", "track.ParticleFilter", None),
    ("sep.DelayAndSum", "sep", "sep.DelayAndSum", None),
    ("sep.Mvdr", "sep", "sep.Mvdr", None),
]
METRICS = [  # (summary key, column, format, better: +1 higher, -1 lower)
    ("detection_rate", "detection", "{:.2f}", +1),
    ("loc_error_median_deg", "median error (deg)", "{:.2f}", -1),
    ("id_switches", "id switches", "{:.0f}", -1),
    ("longest_false_track_s", "longest false track (s)", "{:.2f}", -1),
    ("siri_reverb_db", "SIR gain (dB)", "{:.1f}", +1),
    ("stoi", "STOI", "{:.3f}", +1),
    ("post_siri_reverb_db", "post-filtered SIR gain (dB)", "{:.1f}", +1),
]


def run_config(label: str, block: str | None, new_type: str | None, extra: str | None, scenes: list[str],
               audio: bool, work: Path) -> list[dict]:
    """Run one configuration on every scene; return one row of metrics and block times per scene."""
    from flowears.evaluate.regression import run_scene
    from flowears.testing import swap_type

    graph = GRAPH
    if block is not None:
        graph = work / f"manyears-{label.replace(' ', '-').replace('.', '-')}.yaml"
        graph.write_text(swap_type(GRAPH.read_text(), block, new_type, extra))
    rows = []
    for scene in scenes:
        t0 = time.perf_counter()
        m = run_scene(graph, ROOT / "tests" / "scenes" / f"{scene}.yaml", workdir=work / label.replace(" ", "_"),
                      sets=None, audio=audio)
        result = m.pop("run_result")
        frames = max(result.frames, 1)
        rows.append({"config": label, "scene": scene, "block": block, **m["summary"],
                     "block_ms_per_frame": (1e3 * result.profile[block].seconds / frames) if block else None,
                     "loc_ms": 1e3 * result.profile["loc"].seconds / frames,
                     "track_ms": 1e3 * result.profile["track"].seconds / frames,
                     "sep_ms": 1e3 * result.profile["sep"].seconds / frames,
                     "rtf": result.real_time_factor, "wall": time.perf_counter() - t0})
        print(f"  {label:<34} {scene:<13} detection {rows[-1].get('detection_rate')}  "
              f"median {rows[-1].get('loc_error_median_deg')}  ({rows[-1]['wall']:.1f} s)", file=sys.stderr)
    return rows


def _cell(values: list, fmt: str, better: int) -> str:
    got = [v for v in values if isinstance(v, int | float) and not (isinstance(v, float) and math.isnan(v))]
    if not got:
        return "—"
    mean = sum(got) / len(got)
    worst = min(got) if better > 0 else max(got)
    return f"{fmt.format(mean)} ({fmt.format(worst)})"


def tables(rows: list[dict], scenes: list[str]) -> str:
    """The two markdown tables: accuracy (mean over scenes, worst scene in brackets) and cost."""
    configs = list(dict.fromkeys(r["config"] for r in rows))
    head = ["configuration", *(col for _, col, _, _ in METRICS)]
    out = [f"Scenes: {', '.join(scenes)}. Mean over the scenes, the worst scene in brackets.", "",
           "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for c in configs:
        mine = [r for r in rows if r["config"] == c]
        out.append("| " + " | ".join([c, *(_cell([r.get(k) for r in mine], f, b) for k, _, f, b in METRICS)]) + " |")
    out += ["", "| configuration | loc ms/frame | track ms/frame | sep ms/frame | graph real-time factor |",
            "| --- | --- | --- | --- | --- |"]
    for c in configs:
        mine = [r for r in rows if r["config"] == c]
        mean = {k: sum(r[k] for r in mine) / len(mine) for k in ("loc_ms", "track_ms", "sep_ms", "rtf")}
        out.append(f"| {c} | {mean['loc_ms']:.2f} | {mean['track_ms']:.2f} | {mean['sep_ms']:.2f} | "
                   f"{mean['rtf']:.3f} |")
    return "\n".join(out) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", nargs="*", default=list(SCENES))
    parser.add_argument("--configs", nargs="*", help="labels of the configurations to run (default: all)")
    parser.add_argument("--no-audio", action="store_true", help="skip the separation metrics (faster)")
    parser.add_argument("--markdown", help="also write the tables to this file")
    ns = parser.parse_args()
    configs = [c for c in CONFIGS if not ns.configs or c[0] in ns.configs]
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="flowears-families-") as tmp:
        for label, block, new_type, extra in configs:
            rows += run_config(label, block, new_type, extra, ns.scenes, not ns.no_audio, Path(tmp))
    text = tables(rows, ns.scenes)
    print(text)
    if ns.markdown:
        Path(ns.markdown).write_text(text)


if __name__ == "__main__":
    main()
