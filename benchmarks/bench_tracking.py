"""Per-frame cost of the tracking blocks, against the full (S+2)^Q enumeration in the same run.

Runs ``track.ParticleFilter`` and ``track.Kalman`` (through :func:`flowears.testing.run_block`, in
batches of 64 frames as a file graph would) on synthetic potential streams at 48 kHz, hop 512
(93.75 frames/s), and prints the mean time per frame:

* ``gated``: the default assignment (exact enumeration of small problems, gating and the subset
  recursion for larger ones);
* ``exhaustive``: every one of the (N+2)^Q assignments of the Q potentials to the N filters alive
  (the paper's (S+2)^Q of eqs 13-14, what ODAS does); skipped (``-``) above ``--max-assignments``.

Times are CPU time of this process (as the CPU-seconds quoted for ManyEars C), the best of 3 runs
(1 with ``--quick``): other processes share the machine.

Usage::

    python benchmarks/bench_tracking.py            # about a minute
    python benchmarks/bench_tracking.py --quick    # a few seconds

The real-time budget of the whole graph is 0.2 x 10.7 ms = 2.1 ms a frame (0.12 x 10.7 = 1.3 ms
aimed at); tracking's share is 0.16 ms (real-time factor 0.015) with 2 sources, Q = 4 and 500
particles.  The per-frame cost is mostly the count of numpy calls (about 60 for the particle bank,
45 for the Kalman bank, 40 for the assignment and bookkeeping), not the arithmetic.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flowears.block import StreamMeta
from flowears.blocks.track import Kalman, ParticleFilter
from flowears.blocks.track import synthetic as sy
from flowears.testing import run_block

META = StreamMeta(sample_rate=48000, hop=512, frame_length=1024)


def scene(sources: int, q: int, frames: int, seed: int = 0) -> np.ndarray:
    """Potentials of ``sources`` static speakers spread in azimuth (and elevation), ``(T, Q, 5)``."""
    trajectories = np.stack([sy.static(360.0 * s / sources, frames, 15.0 * (s % 3) - 10.0)
                             for s in range(sources)])
    return sy.potentials_stream(trajectories, q=q, seed=seed)


def timed(make, potentials: np.ndarray, warmup: int, repeats: int) -> tuple[float, np.ndarray]:
    """CPU milliseconds a frame over the frames after ``warmup`` (best of ``repeats`` fresh runs:
    the machine is shared, the minimum is the least disturbed), and the tracks of the last run."""
    best = np.inf
    for _ in range(repeats):
        block = make()
        first = run_block(block, {"potentials": potentials[:warmup]}, META, batch=64)["tracks"]
        start = time.process_time()
        rest = [block.process(potentials=potentials[i:i + 64])["tracks"]
                for i in range(warmup, potentials.shape[0], 64)]
        best = min(best, time.process_time() - start)
    return 1000.0 * best / (potentials.shape[0] - warmup), np.concatenate([first] + rest)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames and cases")
    parser.add_argument("--frames", type=int, default=None, help="frames timed per case (default 600)")
    parser.add_argument("--max-assignments", type=float, default=3e5,
                        help="skip the exhaustive baseline above this many assignments")
    args = parser.parse_args()
    timed_frames = args.frames or (150 if args.quick else 600)
    warmup = 100
    cases = [(2, 4), (4, 4), (2, 6), (2, 8), (4, 6), (4, 8), (8, 8), (8, 12)]
    repeats = 3
    if args.quick:
        cases, repeats = [(2, 4), (2, 8), (8, 12)], 1
    print(f"tracking, 48 kHz hop 512 ({META.frame_rate:.2f} frames/s), 500 particles, "
          f"{timed_frames} frames timed after {warmup} of warm-up; CPU ms per frame")
    print(f"{'block':15s} {'sources':>7s} {'Q':>3s} {'(N+2)^Q':>9s} {'gated':>8s} {'exhaustive':>11s} "
          f"{'speed-up':>9s} {'tracked':>8s}")
    for cls in (ParticleFilter, Kalman):
        for sources, q in cases:
            pot = scene(sources, q, warmup + timed_frames)
            gated_ms, tracks = timed(cls, pot, warmup, repeats)
            tracked = int((tracks[-1, :, 0] >= 0).sum())
            # the exhaustive baseline enumerates over the tracks alive (tentative ones included)
            count = float(sources + 2) ** q
            if count <= args.max_assignments:
                full_ms, _ = timed(lambda c=cls: c(assignment="exhaustive"), pot, warmup, repeats)
                full, ratio = f"{full_ms:11.3f}", f"{full_ms / gated_ms:8.1f}x"
            else:
                full, ratio = f"{'-':>11s}", f"{'-':>9s}"
            print(f"{cls.__name__:15s} {sources:7d} {q:3d} {count:9.0e} {gated_ms:8.3f} {full} {ratio} "
                  f"{tracked:8d}", flush=True)
    frame_ms = 1000.0 / META.frame_rate
    print(f"real-time factor 0.2 of the whole graph = {0.2 * frame_ms:.2f} ms a frame; tracking target "
          f"{0.015 * frame_ms:.2f} ms (real-time factor 0.015; 2 sources, Q = 4, 500 particles)")


if __name__ == "__main__":
    main()
