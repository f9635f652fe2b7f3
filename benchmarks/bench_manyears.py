"""Speed of the full ManyEars graph: real-time factor and per-block breakdown.

Run: ``python benchmarks/bench_manyears.py [--scene tests/scenes/static.yaml] [--seconds 10]``.

The input is a simulated scene (8 channels, 48 kHz, two speakers by default), the graph is
``graphs/manyears.yaml`` with the paper's settings (2562 grid points, Q 4, 500 particles, GSS and
post-filter).  Beside it, in the same run, the baseline: the same graph with the straightforward
methods — exhaustive SRP-PHAT search over all grid points and exhaustive enumeration of the
assignment hypotheses, in one process — which is what the reference implementation does.  Ours runs
with the scheduler's default (pipeline stages, one process per core) and in one process, so the gains
of the algorithms and of the second core show apart.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import flowears
from flowears.testing import swap_type

ROOT = Path(__file__).resolve().parent.parent


def cpu_seconds() -> float:
    """CPU of this process and of its finished children (the forked pipeline stages)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def measure(graph: Path, mixture: Path, sets: dict, workdir: Path, repeats: int, processes: int | None):
    best = None
    for _ in range(repeats):
        checked = flowears.load(graph, args={"input": str(mixture)}, sets=sets)
        c0 = cpu_seconds()
        result = flowears.run(checked, output_dir=workdir, processes=processes)
        cpu = cpu_seconds() - c0
        if best is None or result.wall_seconds < best[0].wall_seconds:
            best = (result, cpu)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default=str(ROOT / "tests" / "scenes" / "static.yaml"))
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--no-baseline", action="store_true")
    ns = parser.parse_args()
    from flowears.sim import simulate

    graph = ROOT / "graphs" / "manyears.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        t0 = time.perf_counter()
        sim = simulate(ns.scene, work / "scene", seed=0)
        mixture = Path(getattr(sim, "mixture", work / "scene" / "mixture.wav"))
        print(f"scene {ns.scene} simulated in {time.perf_counter() - t0:.1f} s: {mixture}")
        # The paper's tracker: a particle filter of 500 particles per source (the graph's default is Kalman).
        text = graph.read_text()
        pf_graph = work / "manyears_pf.yaml"
        # the one-line swap: the same tracker lines (the particle filter ignores the Kalman filter's own)
        try:
            pf_text = swap_type(text, "track", "track.ParticleFilter", "particles: 500")
        except ValueError as exc:
            raise SystemExit(f"bench_manyears: could not swap the graph's tracker: {exc}") from None
        pf_graph.write_text(pf_text)
        # processes None: the scheduler's default (one pipeline stage per core); 1: everything in one process.
        configs = [("flowears, graph defaults (Kalman tracker)", graph, {}, None),
                   ("flowears, particle filter of 500 particles (the paper's)", pf_graph, {}, None),
                   ("flowears, particle filter of 500 particles, one process", pf_graph, {}, 1)]
        if not ns.no_baseline:
            configs.append(("baseline: particle filter, exhaustive search and enumeration, one process", pf_graph,
                            {"loc.search": "exhaustive", "track.assignment": "exhaustive"}, 1))
        for name, g, sets, processes in configs:
            result, cpu = measure(g, mixture, sets, work / "run", ns.repeats, processes)
            audio = result.audio_seconds
            print(f"\n{name} [{len(result.stages)} process{'es' if len(result.stages) > 1 else ''}]")
            print(f"  {audio:.1f} s of audio: wall {result.wall_seconds:.2f} s (real-time factor "
                  f"{result.real_time_factor:.3f}), CPU {cpu:.2f} s ({cpu / audio:.3f} CPU-s per s of audio)")
            print("  " + result.profile_table().replace("\n", "\n  "))


if __name__ == "__main__":
    main()
