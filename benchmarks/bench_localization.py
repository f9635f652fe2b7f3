"""Per-frame cost and accuracy of the preprocessing and localization blocks, against a baseline.

Runs on the simulated static scene of the paper (``tests/scenes/static.yaml``: cube array, 48 kHz,
RT60 0.5 s, fan noise at 15 dB SNR; simulated once into the cache), in batches of 64 frames:

- ``noise.Mcra`` and ``noise.SnrWeight`` (budget together: 0.15 ms per frame);
- ``loc.SrpPhat`` with its coarse-to-fine search (budget: 0.6 ms per frame, N 1024, hop 512, 2562
  points, Q 4), and the baseline in the same run: the same block searching every grid point;
- ``loc.Music`` with each of its methods (``sevd``, ``gevd``, ``gsvd``) side by side with ``loc.SrpPhat``,
  all four with the standard graph's localizer parameters (``f_high`` 6 kHz, ``source_distance`` 1.6 m),
  on the same frames, alternating, the best of ``--repeats`` each: the cost of each against SrpPhat's.

It prints milliseconds of CPU per frame (the process's CPU time, which another job on the machine
disturbs less than the wall clock; both are shown) and the accuracy of q0 against the scene's truth.

``--against REV`` also times ``loc.SrpPhat`` as it was at git revision REV (its ``blocks/loc`` files
imported from a temporary folder), side by side in the same run, and says whether the potentials are
bit-identical: the before/after of speed work on the block.

``--calibrate`` also re-derives the E_T of eq 6 on the normalised energy scale: for the frames with
speech it computes the energy on ManyEars C's scale (the weighted-coherence terms summed over all N
two-sided bins and all pairs, at the direction found) and divides ManyEars' E_T = 600 by the median
ratio of the two scales.

BLAS runs on one thread (``OPENBLAS_NUM_THREADS=1`` unless set): the products here are small, and
OpenBLAS's idle worker threads spin, which costs CPU time on a shared 2-core machine for nothing.

Usage: ``python benchmarks/bench_localization.py [--frames 448] [--against REV] [--repeats 3] [--calibrate]``
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import soundfile as sf  # noqa: E402

from flowears.arrays import MicArray  # noqa: E402
from flowears.block import Clock, RunContext, StreamMeta  # noqa: E402
from flowears.blocks.loc import Music, SrpPhat  # noqa: E402
from flowears.blocks.noise import Mcra, SnrWeight  # noqa: E402

FRAME, HOP, BATCH = 1024, 512, 64
GRAPH_LOC = {"f_high": 6000.0, "source_distance": 1.6}     # graphs/manyears.yaml's loc parameters
MUSIC_METHODS = ("sevd", "gevd", "gsvd")


def stft(x: np.ndarray, n: int = FRAME, hop: int = HOP) -> np.ndarray:
    """Frames of the contract: frame l covers samples [(l+1) hop - n, (l+1) hop), sine window: (T, M, K)."""
    m, total = x.shape
    pad = np.concatenate([np.zeros((m, n - hop), x.dtype), x], axis=1)
    frames = total // hop
    w = np.sin(np.pi * (np.arange(n) + 0.5) / n).astype(np.float32)
    idx = np.arange(frames)[:, None] * hop + np.arange(n)[None, :]
    return np.fft.rfft(pad[:, idx].transpose(1, 0, 2) * w, axis=-1).astype(np.complex64)


def start(block, meta: StreamMeta, sizes: dict[str, int]):
    ctx = RunContext(block.type_name, {"spectra": meta}, {}, sizes, 0, Path("."), Clock())
    block.ctx = ctx
    block.start(ctx)
    return block


def timed(fn, frames: int, batch: int = BATCH):
    """Run ``fn(t0, t1)`` over the frames in batches; return outputs, CPU ms per frame, wall ms per frame."""
    outs = []
    c0, w0 = time.process_time(), time.perf_counter()
    for t0 in range(0, frames, batch):
        outs.append(fn(t0, min(frames, t0 + batch)))
    cpu = (time.process_time() - c0) / frames * 1e3
    wall = (time.perf_counter() - w0) / frames * 1e3
    return np.concatenate(outs), cpu, wall


def srp_phat_at(rev: str):
    """``loc.SrpPhat``'s module as it was at git revision ``rev``, imported from a temporary package."""
    import importlib
    import subprocess
    import sys
    import tempfile

    root = Path(__file__).resolve().parent.parent
    pkg = Path(tempfile.mkdtemp(prefix="flowears-loc-")) / "loc_at_rev"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for name in ("srp_phat.py", "grid.py", "planar.py"):
        got = subprocess.run(["git", "show", f"{rev}:blocks/loc/{name}"], cwd=root, capture_output=True, text=True)
        if got.returncode == 0:
            (pkg / name).write_text(got.stdout)
    sys.path.insert(0, str(pkg.parent))
    return importlib.import_module("loc_at_rev.srp_phat")


def truth_directions(truth: dict, frames: int, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: the sources' unit vectors (S, T, 3) and whether each is active (S, T)."""
    t = ((np.arange(frames) + 1) * HOP - FRAME / 2) / sample_rate
    period = truth["frame_period"]
    dirs, active = [], []
    for s in truth["sources"]:
        i = np.clip(np.round(t / period).astype(int), 0, len(s["t"]) - 1)
        dirs.append(np.asarray(s["direction"])[i])
        active.append(np.asarray(s["active"])[i])
    return np.array(dirs), np.array(active)


def accuracy(pot: np.ndarray, dirs: np.ndarray, active: np.ndarray) -> str:
    """Median angle of q0 to the nearest active source, over frames with speech and probability > 0.5."""
    u = pot[:, 0, :3].astype(np.float64)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.einsum("tk,stk->st", u, dirs), -1, 1)))
    ang = np.where(active, ang, np.inf).min(axis=0)
    sel = active.any(axis=0) & (pot[:, 0, 4] > 0.5)
    if not sel.any():
        return "no confident frame"
    a = ang[sel]
    return (f"q0 (P > 0.5, {sel.sum()} frames): median {np.median(a):.2f} deg, "
            f"within 5 deg {np.mean(a < 5):.0%}, within 10 deg {np.mean(a < 10):.0%}")


def manyears_energy(spectra: np.ndarray, weights: np.ndarray, positions: np.ndarray, sample_rate: float,
                    c: float = 343.0, filter_range: int = 5) -> np.ndarray:
    """The first potential source's energy as the ManyEars C beamformer computes it (T,).

    Weighted PHAT with DC zeroed, each pair's correlation summed over all N two-sided bins by an
    inverse FFT, replaced by its running maximum over +-5 samples, read at the integer delays of the
    2562 grid points, summed over pairs; the best point's sum.
    """
    from flowears.blocks.loc.grid import icosphere

    y = weights * spectra / (np.abs(spectra) + 1e-20)
    y[..., 0] = 0.0
    n = 2 * (spectra.shape[-1] - 1)
    pts = icosphere(4).points
    m = positions.shape[0]
    best = np.full(len(spectra), -np.inf)
    total = np.zeros((len(spectra), len(pts)))
    for i in range(m):
        for j in range(i + 1, m):
            r = n * np.fft.irfft(y[:, i] * np.conj(y[:, j]), n)             # sum over the N bins
            r = np.max([np.roll(r, s, axis=1) for s in range(-filter_range, filter_range + 1)], axis=0)
            d = np.round((pts @ (positions[j] - positions[i])) * sample_rate / c).astype(int)
            total += r[:, d % n]
    best = np.maximum(best, total.max(axis=1))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=448, help="frames to process (default 448, 4.8 s)")
    ap.add_argument("--baseline-frames", type=int, default=128, help="frames for the slow baseline")
    ap.add_argument("--calibrate", action="store_true", help="re-derive E_T on the normalised scale")
    ap.add_argument("--against", metavar="REV", help="also time loc.SrpPhat as it was at this git revision")
    ap.add_argument("--repeats", type=int, default=1, help="time loc.SrpPhat (and --against) this many times, "
                    "alternating, and keep the fastest (the machine is shared)")
    args = ap.parse_args()

    from flowears.sim import demo_scene, simulate_cached

    folder = simulate_cached(demo_scene())
    truth = json.loads((folder / "truth.json").read_text())
    audio, fs = sf.read(str(folder / truth["mixture"]), dtype="float32", always_2d=True)
    positions = np.asarray(truth["array"]["positions"])
    arr = MicArray("scene", positions)
    x = stft(audio.T)[:args.frames]
    frames, m, k = x.shape
    meta = StreamMeta(sample_rate=fs, hop=HOP, frame_length=FRAME, array=arr)
    sizes = {"M": m, "K": k, "Q": 4}
    print(f"input: {folder.name}, {m} mics, {fs:.0f} Hz, N {FRAME}, hop {HOP} ({HOP / fs * 1e3:.2f} ms of audio "
          f"per frame), {frames} frames in batches of {BATCH}")

    mcra = start(Mcra(), meta, sizes)
    noise, c_mcra, w_mcra = timed(lambda a, b: mcra.process(x[a:b])["noise"], frames)
    wgt = start(SnrWeight(), meta, sizes)
    weights, c_w, w_w = timed(lambda a, b: wgt.process(noise[a:b], x[a:b])["weights"], frames)

    t0 = time.process_time()
    start(SrpPhat(), meta, sizes)              # the tables, timed once
    setup = time.process_time() - t0
    blocks = {"now": SrpPhat}
    if args.against:
        blocks[args.against] = srp_phat_at(args.against).SrpPhat
    runs: dict[str, tuple] = {}
    for _ in range(max(1, args.repeats)):
        for key, cls in blocks.items():
            b = start(cls(), meta, sizes)
            got = timed(lambda a, c, b=b: b.process(x[a:c], weights[a:c])["potentials"], frames)
            if key not in runs or got[1] < runs[key][1]:
                runs[key] = got
    pot, c_srp, w_srp = runs["now"]
    nb = min(args.baseline_frames, frames)
    base = start(SrpPhat(search="exhaustive"), meta, sizes)
    pot_b, c_base, w_base = timed(lambda a, b: base.process(x[a:b], weights[a:b])["potentials"], nb)
    # the MUSIC family side by side with SrpPhat, all with the standard graph's localizer parameters, on the
    # same frames, alternating (best of --repeats each)
    family = {"SrpPhat": lambda: SrpPhat(**GRAPH_LOC)}
    family.update({f"Music {m}": (lambda m=m: Music(method=m, **GRAPH_LOC)) for m in MUSIC_METHODS})
    side: dict[str, tuple] = {}
    for _ in range(max(1, args.repeats)):
        for key, make in family.items():
            b = start(make(), meta, sizes)
            got = timed(lambda a, c, b=b: b.process(x[a:c], weights[a:c])["potentials"], frames)
            if key not in side or got[1] < side[key][1]:
                side[key] = got

    budget = HOP / fs * 1e3
    print(f"\n{'block':44s} {'CPU ms/frame':>12s} {'wall ms/frame':>13s} {'x real time':>11s}")
    rows = [("noise.Mcra", c_mcra, w_mcra), ("noise.SnrWeight", c_w, w_w),
            ("  Mcra + SnrWeight (budget 0.15)", c_mcra + c_w, w_mcra + w_w),
            ("loc.SrpPhat coarse-to-fine (budget 0.6)", c_srp, w_srp),
            (f"loc.SrpPhat every grid point (baseline, {nb} fr)", c_base, w_base)]
    if args.against:
        pot_r, c_r, w_r = runs[args.against]
        rows.insert(4, (f"loc.SrpPhat at {args.against} (same run)", c_r, w_r))
    for name, c, w in rows:
        print(f"{name:44s} {c:12.3f} {w:13.3f} {c / budget:11.3f}")
    print(f"\nthe graph's localizer ({', '.join(f'{k} {v}' for k, v in GRAPH_LOC.items())}), side by side:")
    ref = side["SrpPhat"][1]
    for key, (_, c, w) in side.items():
        print(f"{'loc.' + key:44s} {c:12.3f} {w:13.3f} {c / budget:11.3f}   {c / ref:.2f} x SrpPhat")
    for key, (p, _, _) in side.items():
        print(f"  {key:12s} accuracy:", accuracy(p, *truth_directions(truth, frames, fs)))
    if args.against:
        print(f"loc.SrpPhat now against {args.against}: {c_r / c_srp:.2f} times faster (CPU, best of "
              f"{max(1, args.repeats)}); potentials bit-identical: {np.array_equal(pot, pot_r)}")
    print(f"SrpPhat start-up (tables): {setup * 1e3:.0f} ms; speed-up over the baseline: {c_base / c_srp:.1f}x")
    ua, ub = pot[:nb, :, :3].astype(np.float64), pot_b[:, :, :3].astype(np.float64)
    ua /= np.linalg.norm(ua, axis=-1, keepdims=True)
    ub /= np.linalg.norm(ub, axis=-1, keepdims=True)
    apart = np.degrees(np.arccos(np.clip(np.sum(ua * ub, -1), -1, 1)))
    conf = pot_b[:, 0, 4] > 0.1
    short = (pot_b[:, :, 3] - pot[:nb, :, 3]).mean(axis=0)
    print(f"against the baseline: q0 the same (within 0.01 deg) on {np.mean(apart[conf, 0] < 0.01):.0%} of "
          f"the {conf.sum()} frames with P0 > 0.1 and on {np.mean(apart[:, 0] < 0.01):.0%} of all; mean energy "
          f"shortfall per q {np.array2string(short, precision=4)} (energies ~{pot_b[conf, 0, 3].mean():.3f})")

    dirs, active = truth_directions(truth, frames, fs)
    print("accuracy:", accuracy(pot, dirs, active))

    if args.calibrate:
        speech = active.any(axis=0) & (pot[:, 0, 4] > 0.1)
        e_me = manyears_energy(x[speech].astype(np.complex128), weights[speech], positions, fs)
        ratio = e_me / pot[speech, 0, 3]
        med = float(np.median(ratio))
        print(f"\ncalibration over {speech.sum()} speech frames: ManyEars C's energy / normalised energy = "
              f"median {med:.0f} (quartiles {np.percentile(ratio, 25):.0f}-{np.percentile(ratio, 75):.0f}); "
              f"E_T 600 -> {600 / med:.3f}, robot E_T 450 -> {450 / med:.3f}")
        print(f"normalised q0 energy over speech frames: median {np.median(pot[speech, 0, 3]):.3f}, "
              f"over frames without speech: median {np.median(pot[~active.any(axis=0), 0, 3]):.3f}; "
              f"ManyEars energy over speech frames: median {np.median(e_me):.0f}")


if __name__ == "__main__":
    main()
