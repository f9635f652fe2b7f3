"""Accuracy of a graph on the paper's scenes, beside the reference systems' scores.

Run: ``python benchmarks/bench_accuracy.py [--set block.param=value ...] [--scenes static moving_b] [--seed 1]``.

Each scene of ``tests/scenes/`` is simulated once (cached), the graph runs on its mixture, and
``flowears eval`` scores it.  The reference columns are the scores of ManyEars C (its cube tuning)
and ODAS (the better of its two trackers) measured on simulations of the same scenes, from issue 4.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from flowears.evaluate.regression import run_scene
from flowears.yamlpos import parse_scalar

ROOT = Path(__file__).resolve().parent.parent
SCENES = ("static", "moving_a", "moving_b", "four_sources", "hard")

# scene -> metric -> (ManyEars C, ODAS); None where the reference did not report it
REFERENCE = {
    "static": {"detection_rate": (0.68, 1.00), "loc_error_median_deg": (1.8, 0.9), "onset_latency_s": (3.0, 0.11),
               "siri_reverb_db": (9.6, 7.3), "post_stoi": (0.54, 0.78)},
    "moving_a": {"detection_rate": (0.16, 0.93), "loc_error_median_deg": (7.0, 3.3)},
    "moving_b": {"detection_rate": (0.22, 0.95), "loc_error_median_deg": (None, 3.1)},
    "four_sources": {"detection_rate": (0.34, 0.68), "onset_latency_s": (None, 3.2)},
    "hard": {"detection_rate": (0.68, 0.0), "loc_error_median_deg": (0.8, None), "onset_latency_s": (3.3, None)},
}
COLUMNS = ("detection_rate", "worst_detection_rate", "loc_error_median_deg", "worst_loc_error_median_deg",
           "onset_latency_s", "worst_onset_latency_s", "longest_false_track_s", "id_switches", "swaps",
           "siri_reverb_db", "stoi", "post_stoi")


def fmt(v) -> str:
    if v is None:
        return "-"
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--graph", default=str(ROOT / "graphs" / "manyears.yaml"))
    parser.add_argument("--scenes", nargs="*", default=list(SCENES))
    parser.add_argument("--set", action="append", default=[], dest="sets", metavar="BLOCK.PARAM=VALUE")
    parser.add_argument("-a", "--arg", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--seed", type=int, default=None,
                        help="simulate the scenes with this seed (default: each scene's own, as the tests)")
    parser.add_argument("--no-audio", action="store_true", help="skip the separation metrics (faster)")
    parser.add_argument("--json", help="write all metrics to this file")
    ns = parser.parse_args()
    sets = {k: parse_scalar(v) for k, _, v in (s.partition("=") for s in ns.sets)}
    args = {k: parse_scalar(v) for k, _, v in (s.partition("=") for s in ns.arg)}
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ns.scenes:
            t0 = time.perf_counter()
            m = run_scene(ns.graph, ROOT / "tests" / "scenes" / f"{name}.yaml", args=args, sets=sets,
                          workdir=Path(tmp), seed=ns.seed, audio=not ns.no_audio)
            results[name] = m
            s = m["summary"]
            seed = f", seed {ns.seed}" if ns.seed is not None else ""
            print(f"\n{name}{seed} ({time.perf_counter() - t0:.0f} s)")
            for key in COLUMNS:
                if key in s:
                    ref = REFERENCE.get(name, {}).get(key)
                    refs = f"   ManyEars C {fmt(ref[0])}, ODAS {fmt(ref[1])}" if ref else ""
                    print(f"  {key:<28} {fmt(s[key]):>8}{refs}")
            for src, v in m["sources"].items():
                print(f"    {src}: detection {fmt(v.get('detection_rate'))}, median "
                      f"{fmt(v.get('loc_error_median_deg'))} deg, onset {fmt(v.get('onset_latency_s'))} s, "
                      f"track {v.get('track_id')}")
    if ns.json:
        Path(ns.json).write_text(json.dumps(results, indent=1, default=str))


if __name__ == "__main__":
    main()
