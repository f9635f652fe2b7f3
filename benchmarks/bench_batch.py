"""Throughput of ``flowears batch`` with 1 and 2 local Dask workers, against the same runs one after another.

Run: ``python benchmarks/bench_batch.py`` (a few minutes; the scenes are simulated once and cached).
The runs: ``graphs/manyears.yaml`` on ``--scenes`` one-talker scenes (3 s, 16 kHz, the 4-microphone board;
at noise seeds 0..N-1) times a sweep of 4 values of ``e_t``, each scored as
``flowears eval`` scores it.  Side by
side, in the same session:

- sequential: :func:`flowears.batch.worker.run_one` on every run in this process, one after another (the
  imports done before the clock starts);
- batch, 1 and 2 workers: :func:`flowears.batch.engine.run_batch` on a new LocalCluster, the clock
  around all of it (cluster start, the workers' imports, the runs, shutdown), into a new folder each time.

Printed: total seconds, runs per minute, the mean wall and CPU seconds of a run (run and scoring) as
measured inside the worker, and the engine's cost: batch with 1 worker minus sequential, in total and
per run.  The machine's load average goes with them: on a shared machine the wall clock is not ours.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
GRAPH = ROOT / "graphs" / "manyears.yaml"
ARGS = {"hop": 256, "frame": 512, "f_high": 8000}
#: A sweep as a tuning session would do one (the localizer's energy threshold): 4 runs per scene.
SWEEP = {"e_t": [0.001, 0.0015, 0.002, 0.0025]}

# One talker in a small room: a run of a third of a second, so that the engine's own costs show.
SCENE = """\
scene: 1
name: batch_tiny
doc: one talker in a small room, for tests/batch
sample_rate: 16000
duration: 3.0
seed: 5
room: {dimensions: [5.0, 4.0, 3.0], rt60: 0.3}
array: {file: respeaker_usb4, position: [2.6, 2.1, 1.2], orientation: {yaw: 0, pitch: 0, roll: 0}, reference_mic: 0}
sources:
  - name: talker
    speech: {voice: en-us+f5, text: [The birch canoe slid on the smooth planks.], start: 0.2, pause: 0.4}
    level_db: -30
    position: {azimuth: 60, elevation: 20, distance: 1.5}
noise: {snr_db: 20, diffuse: {level_db: 0}, sensor: {level_db: -25}}
"""


def scenes(n: int, workdir: Path) -> list[Path]:
    """The folders of ``n`` simulated scenes (cached by content: simulated once per machine)."""
    from flowears.sim import simulate_cached

    path = workdir / "batch_tiny.yaml"
    path.write_text(SCENE)
    return [simulate_cached(path, seed=i, name=f"batch_tiny_{i}") for i in range(n)]


def sequential(folders: list[Path], out: Path) -> tuple[float, list[dict]]:
    """Every run in this process, one after another; (seconds, rows)."""
    from flowears.batch.inputs import collect_inputs
    from flowears.batch.plan import plan_jobs
    from flowears.batch.worker import run_one
    from flowears.evaluate.regression import _declared_args

    jobs = plan_jobs(GRAPH, collect_inputs([str(f) for f in folders]), SWEEP, ARGS, {}, out, _declared_args(GRAPH))
    t0 = time.perf_counter()
    rows = [run_one(job) for job in jobs]
    return time.perf_counter() - t0, rows


def batch(folders: list[Path], out: Path, workers: int) -> tuple[float, list[dict]]:
    """The same runs through flowears batch on a LocalCluster of ``workers``; (seconds, rows)."""
    from flowears.batch.engine import BatchSettings, run_batch

    settings = BatchSettings(GRAPH, [str(f) for f in folders], out, sweep=SWEEP, args=dict(ARGS), workers=workers,
                             quiet=True)
    t0 = time.perf_counter()
    report = run_batch(settings)
    return time.perf_counter() - t0, report.rows


def engine_fixed(workers: int) -> float:
    """Seconds to start a LocalCluster, import flowears in its workers, and stop it: no run."""
    from flowears.batch.engine import BatchSettings, _client
    from flowears.batch.plugin import WarmUp

    t0 = time.perf_counter()
    client, cluster = _client(BatchSettings(GRAPH, [], Path("."), workers=workers))
    client.register_plugin(WarmUp())
    client.close()
    cluster.close()
    return time.perf_counter() - t0


def _mean(rows: list[dict], key: str) -> float:
    values = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
    return sum(values) / len(values) if values else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=8, help="runs per mode (default 8)")
    ns = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    folders = scenes(ns.scenes, work)
    # warm this process (imports, block library, evaluation) so that sequential times only the runs
    from flowears.batch.plugin import WarmUp

    WarmUp().setup(None)
    results = {}
    load = [os.getloadavg()[0]]
    results["sequential, 1 process"] = sequential(folders, work / "seq")
    load.append(os.getloadavg()[0])
    for workers in (1, 2):
        results[f"batch, {workers} worker{'s' * (workers > 1)}"] = batch(folders, work / f"batch{workers}", workers)
        load.append(os.getloadavg()[0])
    print(f"{ns.scenes * 4} runs of graphs/manyears.yaml ({ns.scenes} scenes of 3 s, 16 kHz, 4 microphones, x 4 "
          f"values of e_t) with scoring; "
          f"{os.cpu_count()} cores, load average {min(load):.1f}-{max(load):.1f}\n")
    print(f"{'mode':<24} {'total s':>8} {'runs/min':>9} {'run wall s':>11} {'run CPU s':>10} {'eval s':>7}")
    for mode, (total, rows) in results.items():
        flat = rows if isinstance(rows[0].get("wall_s"), str) else [{k: str(v) for k, v in r.items()} for r in rows]
        failed = [r for r in flat if r["status"] != "complete"]
        if failed:
            print(f"{mode}: {len(failed)} runs not complete: {failed[0]['error']}", file=sys.stderr)
        print(f"{mode:<24} {total:8.1f} {len(rows) / total * 60:9.1f} {_mean(flat, 'wall_s'):11.2f} "
              f"{_mean(flat, 'cpu_s'):10.2f} {_mean(flat, 'eval_s'):7.2f}")
    seq = results["sequential, 1 process"][0]
    one, two = results["batch, 1 worker"][0], results["batch, 2 workers"][0]
    n = len(results["sequential, 1 process"][1])
    fixed = {w: engine_fixed(w) for w in (1, 2)}
    print(f"\nengine overhead (1 worker - sequential): {one - seq:.1f} s in total, of which {fixed[1]:.1f} s "
          f"start and stop (cluster, imports in the workers; {fixed[2]:.1f} s with 2), "
          f"{(one - seq - fixed[1]) / n:.3f} s per run")
    print(f"speed-up: 2 workers against 1 x{one / two:.2f}, against sequential x{seq / two:.2f}; without start and "
          f"stop x{(one - fixed[1]) / (two - fixed[2]):.2f} and x{seq / (two - fixed[2]):.2f}")
    with (work / "bench.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["mode", "total_s", "runs_per_min"])
        w.writerows([m, f"{t:.2f}", f"{len(r) / t * 60:.2f}"] for m, (t, r) in results.items())
    print(f"(folders and bench.csv in {work})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
