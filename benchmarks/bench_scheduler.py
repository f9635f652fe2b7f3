"""Scheduler overhead per block call, and the passthrough graph's real-time factor.

Run: ``python benchmarks/bench_scheduler.py`` (about a minute).  Every number is
printed beside a baseline measured in the same run:

- overhead: a chain of no-op blocks run by the scheduler, against the same
  ``process`` calls made from a bare Python loop;
- passthrough: ``graphs/passthrough.yaml`` on 10 s of 8-channel 48 kHz audio
  (batch 64 and batch 1), against ``scipy.signal.stft``/``istft`` on the same array.

``--blocks [--against REV]`` instead times every block of ``graphs/manyears.yaml`` on the simulated
static scene by its own CPU time (``time.thread_time`` around each ``process`` call: the machine is
shared, the wall clock is not the block's), as a real-time factor, best of ``--repeats`` runs; with
``--against`` the whole tree as it was at git revision REV runs the same graph file alternately in
the same session, and the outputs of the two are compared (JSON lines byte for byte, WAV samples).
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import soundfile as sf

import flowears

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_overhead(workdir: Path, blocks: int = 20, frames: int = 4000, repeats: int = 3) -> None:
    rate, hop = 16000, 16
    sf.write(workdir / "tiny.wav", np.zeros((frames * hop, 1), np.float32), rate, subtype="FLOAT")
    names = [f"n{i}" for i in range(blocks)]
    lines = "\n".join(f"  {n}: {{type: {HERE / 'noop_blocks.py'}:NoOp}}" for n in names)
    graph = workdir / "noops.yaml"
    graph.write_text(f"flowears: 1\nblocks:\n  src: {{type: io.FileSource, path: tiny.wav, hop: {hop}}}\n{lines}\n"
                     f"connect:\n  - src -> {' -> '.join(names)}\n")
    checked = flowears.load(graph)

    def scheduled():
        flowears.run(checked, batch=1, output_dir=workdir)

    x = np.zeros((1, 1, hop), np.float32)
    noop = checked.blocks["n0"]

    def bare():
        for _ in range(frames):
            v = x
            for _ in range(blocks):
                v = noop.process(samples=v)["out"]

    t_sched = best_of(repeats, scheduled)
    t_bare = best_of(repeats, bare)
    calls = blocks * frames
    print(f"scheduler overhead: {blocks} no-op blocks x {frames} frames at batch 1")
    print(f"  scheduled run      {t_sched:8.3f} s  = {1e6 * t_sched / calls:6.2f} us per block call")
    print(f"  bare Python loop   {t_bare:8.3f} s  = {1e6 * t_bare / calls:6.2f} us per block call (baseline)")
    print(f"  scheduler's own cost: {1e6 * (t_sched - t_bare) / calls:6.2f} us per block call "
          f"(reading, routing, shape checks, profiling)")


def bench_passthrough(workdir: Path, seconds: float = 10.0, repeats: int = 3) -> None:
    from scipy import signal

    rate, channels = 48000, 8
    x = (np.random.default_rng(0).standard_normal((int(seconds * rate), channels)) * 0.1).astype(np.float32)
    sf.write(workdir / "ten.wav", x, rate, subtype="FLOAT")
    graph = ROOT / "graphs" / "passthrough.yaml"
    print(f"passthrough: {seconds:.0f} s of {channels}-channel {rate // 1000} kHz audio, N 1024, hop 512")
    for batch in (64, 1):
        checked = flowears.load(graph, args={"input": str(workdir / "ten.wav"), "output": "pt.wav"})
        t = best_of(repeats, lambda c=checked, b=batch: flowears.run(c, batch=b, output_dir=workdir))
        print(f"  flowears batch {batch:<3}  {t:7.3f} s   real-time factor {t / seconds:.4f}")
    win = np.sin(np.pi * (np.arange(1024) + 0.5) / 1024)

    def scipy_round_trip():
        _, _, z = signal.stft(x.T, fs=rate, window=win, nperseg=1024, noverlap=512, boundary=None, padded=True)
        _, y = signal.istft(z, fs=rate, window=win, nperseg=1024, noverlap=512, boundary=False)
        sf.write(workdir / "scipy.wav", y.T.astype(np.float32), rate, subtype="FLOAT")

    t = best_of(repeats, scipy_round_trip)
    print(f"  scipy stft+istft   {t:7.3f} s   real-time factor {t / seconds:.4f} (baseline, whole array at once)")


SMALL = ("stft", "noise", "weight", "sep_wave", "post_wave", "potentials", "tracks", "separated", "postfiltered")


def block_cpu_worker(graph: str, mixture: str, out: str) -> None:
    """Run the graph once, each block's ``process`` timed by CPU time; print a JSON line of the times."""
    checked = flowears.load(graph, args={"input": mixture})
    seconds = dict.fromkeys(checked.blocks, 0.0)
    for name, block in checked.blocks.items():
        if hasattr(block, "process"):
            def timed(*a, _f=block.process, _n=name, **kw):
                t0 = time.thread_time()
                try:
                    return _f(*a, **kw)
                finally:
                    seconds[_n] += time.thread_time() - t0
            block.process = timed
    # one process: the timings are kept here (a pipelined run would time its later stages in forked children)
    one = {"processes": 1} if "processes" in inspect.signature(flowears.run).parameters else {}
    result = flowears.run(checked, output_dir=out, **one)
    print(json.dumps({"audio": result.audio_seconds, "blocks": seconds}))


def _tree_at(rev: str, dest: Path) -> Path:
    """The repository as it was at ``rev``, importable as ``flowears`` (blocks/ linked in as flowears.blocks)."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    tar = dest / "tree.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as tf:
        tf.extractall(dest / "tree", filter="data")
    (dest / "tree" / "flowears" / "blocks").symlink_to(dest / "tree" / "blocks")
    return dest / "tree"


def _same_outputs(a: Path, b: Path) -> tuple[bool, list[str]]:
    differ = []
    for f in sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.suffix in (".jsonl", ".wav")):
        if not (b / f).exists():
            differ.append(str(f))
        elif f.suffix == ".jsonl":
            if (a / f).read_bytes() != (b / f).read_bytes():
                differ.append(str(f))
        else:
            x, rx = sf.read(a / f, dtype="float32")
            y, ry = sf.read(b / f, dtype="float32")
            if rx != ry or x.shape != y.shape or x.tobytes() != y.tobytes():
                differ.append(str(f))
    return not differ, differ


def bench_blocks(workdir: Path, repeats: int, against: str | None) -> None:
    from flowears.sim import demo_scene, simulate_cached

    mixture = str(simulate_cached(demo_scene()) / "mixture.wav")
    graph = str(ROOT / "graphs" / "manyears.yaml")
    trees = {"now": None}
    if against:
        trees[against] = _tree_at(against, workdir)
    runs: dict[str, list[dict]] = {k: [] for k in trees}
    for r in range(repeats):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]    # alternate: no order bias
        for key in order:
            env = dict(os.environ)
            if trees[key] is not None:
                env["PYTHONPATH"] = str(trees[key]) + os.pathsep + env.get("PYTHONPATH", "")
            out = workdir / f"out-{list(trees).index(key)}"
            got = subprocess.run([sys.executable, __file__, "--worker", graph, mixture, str(out)], env=env,
                                 check=True, capture_output=True, text=True).stdout
            runs[key].append(json.loads(got.strip().splitlines()[-1]))
    audio = runs["now"][0]["audio"]
    names = list(runs["now"][0]["blocks"])
    best = {k: {b: min(r["blocks"].get(b, 0.0) for r in v) / audio for b in names} for k, v in runs.items()}
    print(f"blocks of graphs/manyears.yaml on {Path(mixture).parent.name} ({audio:.1f} s): CPU real-time factor "
          f"of each block's process(), best of {repeats}")
    print(f"  {'block':14s}" + "".join(f"{k:>12s}" for k in trees))
    for b in sorted(names, key=lambda b: -best["now"][b]):
        print(f"  {b:14s}" + "".join(f"{best[k][b]:12.4f}" for k in trees))
    for label, group in (("small blocks", [b for b in names if b in SMALL]), ("all blocks", names)):
        print(f"  {label:14s}" + "".join(f"{sum(best[k][b] for b in group):12.4f}" for k in trees))
    if against:
        same, differ = _same_outputs(workdir / "out-1", workdir / "out-0")
        print(f"  outputs of the two runs identical (JSON lines bytes, WAV samples): "
              f"{'yes' if same else 'no: ' + ', '.join(differ)}")


def main() -> None:
    if len(sys.argv) == 5 and sys.argv[1] == "--worker":
        block_cpu_worker(*sys.argv[2:])
        return
    parser = argparse.ArgumentParser(description=textwrap.dedent(__doc__),
                                     formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer frames and repeats")
    parser.add_argument("--blocks", action="store_true",
                        help="per-block CPU time of graphs/manyears.yaml on the static scene instead")
    parser.add_argument("--against", metavar="REV", help="with --blocks: also the tree at this git revision")
    parser.add_argument("--repeats", type=int, default=3, help="with --blocks: runs of each (best kept)")
    ns = parser.parse_args()
    if ns.blocks:
        with tempfile.TemporaryDirectory() as tmp:
            bench_blocks(Path(tmp), max(1, ns.repeats), ns.against)
        return
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        bench_overhead(work, frames=1000 if ns.quick else 4000, repeats=1 if ns.quick else 3)
        bench_passthrough(work, seconds=2.0 if ns.quick else 10.0, repeats=1 if ns.quick else 3)


if __name__ == "__main__":
    main()
