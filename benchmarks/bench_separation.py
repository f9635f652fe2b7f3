"""Per-frame cost of sep.Gss, sep.Mvdr, sep.DelayAndSum and sep.PostFilter; naive per-bin loops beside.

    python benchmarks/bench_separation.py [--frames 400] [--sources 2] [--array cube8]
    python benchmarks/bench_separation.py --taps run/taps.npz --against HEAD~3

``--taps`` takes the blocks' inputs from a graph run instead of the synthetic scene
(``flowears run graphs/manyears.yaml -a input=... --tap stft.spectra --tap track.tracks --tap
noise.noise``); ``--against REV`` also times the blocks of an older git revision side by side,
in the same process and interleaved, and checks that both give bit-identical outputs.

The paper's setting by default: 8 microphones, 48 kHz, N = 1024 (K = 513), hop 512, i.e. about
94 frames per second; the whole graph must stay under a real-time factor of 0.2, about 2.1 ms per
frame for everything. The blocks run through ``flowears.testing.run_block`` in batches of 64
frames, as a file run does; the baselines are the same equations written bin by bin (for GSS,
``flowears.blocks.sep.gss.adapt_per_bin``; for the post-filter, ``postfilter_per_bin`` below),
and their outputs are compared with the blocks' so the speed-up is for the same result.
Times are CPU time of this process (``time.process_time``, what a real-time factor in
CPU-seconds per second of audio counts), the best of ``--repeat`` runs: on a shared machine the
wall clock also counts the other processes.
"""

from __future__ import annotations

import argparse
import importlib
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.special

from flowears.arrays import MicArray
from flowears.block import StreamMeta
from flowears.blocks.sep import DelayAndSum, Gss, Mvdr, PostFilter
from flowears.blocks.sep.gss import GeometricSourceSeparation, adapt_per_bin
from flowears.blocks.sep.postfilter import MultiSourcePostFilter
from flowears.blocks.sep.steering import Steering
from flowears.testing import run_block


def scene(array: MicArray, sources: int, frames: int, fs: float, n: int, seed: int = 0):
    """Far-field mixture of speech-like sources (STFT domain) and static tracks."""
    rng = np.random.default_rng(seed)
    k = n // 2 + 1
    az = np.radians(np.linspace(-150, 150, sources, endpoint=False) + 20)
    u = np.stack([np.cos(az), np.sin(az), np.full(sources, 0.1)], axis=1)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    tau = array.delays(u, fs)                                           # (S, M)
    a = np.exp(-2j * np.pi * tau[:, :, None] * np.arange(k) / n)        # (S, M, K)
    env = np.repeat(rng.random((sources, frames // 8 + 1)) < 0.7, 8, axis=1)[:, :frames]
    s = (rng.standard_normal((sources, frames, k)) + 1j * rng.standard_normal((sources, frames, k)))
    s *= env[:, :, None] / (1 + np.arange(k) / 60)
    x = np.einsum("smk,stk->tmk", a, s)
    x += 0.05 * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape))
    trk = np.zeros((frames, sources, 5))
    trk[:, :, 0] = np.arange(1, sources + 1)
    trk[:, :, 1:4] = u
    return x.astype(np.complex64), trk


def postfilter_per_bin(pf: MultiSourcePostFilter, y: np.ndarray, state: dict) -> np.ndarray:
    """The post-filter of one frame written bin by bin with scalars (the naive baseline).

    ``state`` holds per-(source, bin) Python floats; starts empty (every slot new at frame 0).
    """
    n_src, k_total = y.shape
    a_s, a_p, a_d, delta = (float(v) for v in pf.mcra)
    first = not state
    power = [[float(abs(y[s, k]) ** 2) + 1e-30 for k in range(k_total)] for s in range(n_src)]
    if first:
        for s in range(n_src):
            for k in range(k_total):
                lo, hi = max(k - 1, 0), min(k + 1, k_total - 1)
                lo, hi = (1 if k == 0 else lo), (k_total - 2 if k == k_total - 1 else hi)
                sf = 0.25 * power[s][lo] + 0.5 * power[s][k] + 0.25 * power[s][hi]
                state[s, k] = dict(S=sf, Smin=0.01 * sf, Stmp=0.01 * sf, p=1.0, lam=0.01 * sf, Z=0.0, r=0.0,
                                   sh1=0.0, xis=0.0)
        state["count"] = 0
    restart = state["count"] % pf.window_frames == 0
    xi_all, v_all, lg_all = {}, {}, {}
    for s in range(n_src):
        for k in range(k_total):
            st = state[s, k]
            lo, hi = (1 if k == 0 else k - 1), (k_total - 2 if k == k_total - 1 else k + 1)
            sf = 0.25 * power[s][lo] + 0.5 * power[s][k] + 0.25 * power[s][hi]
            st["S"] = a_s * st["S"] + (1 - a_s) * sf
            if restart:
                st["Smin"], st["Stmp"] = min(st["Stmp"], st["S"]), st["S"]
            else:
                st["Smin"], st["Stmp"] = min(st["Smin"], st["S"]), min(st["Stmp"], st["S"])
            st["p"] = max(a_p * st["p"] + (1 - a_p) * (st["S"] > delta * st["Smin"]), 1e-30)
            ad = a_d + (1 - a_d) * st["p"]
            st["lam"] = ad * st["lam"] + (1 - ad) * power[s][k]
            st["Z"] = float(pf.alpha_s) * st["Z"] + (1 - float(pf.alpha_s)) * power[s][k]
    for s in range(n_src):
        for k in range(k_total):
            st = state[s, k]
            leak = sum(state[o, k]["Z"] for o in range(n_src) if o != s)
            lam = max(st["lam"] + float(pf.eta) * leak, 1e-30)
            gamma = power[s][k] / lam
            ap = min(st["r"] ** 2 + float(pf.alpha_p_min), 1.0)
            xi = max((1 - ap) * st["sh1"] / lam + ap * max(gamma - 1, 0.0), 1e-3)
            r = xi / (1 + xi)
            v = gamma * r
            lg = min(math.log(r) + 0.5 * float(scipy.special.exp1(max(v, 1e-12))), 0.0)
            st["r"], st["sh1"] = r, math.exp(2 * lg) * power[s][k]
            st["xis"] += float(pf.alpha_zeta) * (xi - st["xis"])
            xi_all[s, k], v_all[s, k], lg_all[s, k] = xi, v, lg
    gains = np.zeros((n_src, k_total), np.float32)
    hl, hg = pf.h_local.astype(float), pf.h_global.astype(float)
    tl, tg, tf = (float(t) for t in pf.theta2)
    for s in range(n_src):
        xs = [state[s, k]["xis"] for k in range(k_total)]
        zf = sum(xs) / k_total
        for k in range(k_total):
            def avg(h, k=k, xs=xs):
                half = len(h) // 2
                total = 0.0
                for j, w in enumerate(h):
                    i = abs(k + j - half)
                    i = 2 * (k_total - 1) - i if i > k_total - 1 else i
                    total += w * xs[i]
                return total
            zl, zg = avg(hl), avg(hg)
            inv = (1 + tl / max(zl * zl, 1e-30)) * (1 + tg / max(zg * zg, 1e-30)) * (1 + tf / max(zf * zf, 1e-30))
            odds = min(inv - 1, float(pf.odds_max))
            p = 1 / (1 + odds * (1 + xi_all[s, k]) * math.exp(-v_all[s, k]))
            gains[s, k] = math.exp(float(pf.log_gmin) + p * (lg_all[s, k] - float(pf.log_gmin)))
    state["count"] += 1
    return gains


def revision_blocks(rev: str):
    """The ``sep`` package of git revision ``rev`` imported under another name (for side-by-side timing)."""
    root = Path(__file__).resolve().parents[1]
    name = "sep_" + "".join(c if c.isalnum() else "_" for c in rev)
    pkg = Path(tempfile.mkdtemp()) / name
    pkg.mkdir()
    files = subprocess.run(["git", "ls-tree", "--name-only", f"{rev}:blocks/sep"], cwd=root, check=True,
                           capture_output=True, text=True).stdout.split()
    for f in files:
        if f.endswith(".py"):
            text = subprocess.run(["git", "show", f"{rev}:blocks/sep/{f}"], cwd=root, check=True,
                                  capture_output=True, text=True).stdout
            (pkg / f).write_text(text.replace("flowears.blocks.sep.", f"{name}."))
    sys.path.insert(0, str(pkg.parent))
    return importlib.import_module(name)


def side_by_side(old, x, trk, noise, meta, repeat: int) -> None:
    """Time Gss and PostFilter of the working tree and of ``old`` interleaved; compare their outputs."""
    from flowears.blocks import sep as new

    t_total = x.shape[0]
    best = {(who, b): math.inf for who in ("old", "new") for b in ("gss", "post")}
    outs = {}
    for _ in range(repeat):
        for who, mod in (("old", old), ("new", new)):
            t0 = time.process_time()
            y = run_block(mod.Gss(), {"spectra": x, "tracks": trk}, meta, batch=64)["separated"]
            t1 = time.process_time()
            inputs = {"separated": y, "tracks": trk} | ({} if noise is None else {"noise": noise})
            z = run_block(mod.PostFilter(), inputs, meta, batch=64)["postfiltered"]
            t2 = time.process_time()
            best[who, "gss"] = min(best[who, "gss"], t1 - t0)
            best[who, "post"] = min(best[who, "post"], t2 - t1)
            outs[who] = (y, z)
    print(f"\n{'CPU ms/frame':22s} {'old':>8s} {'new':>8s} {'speed-up':>9s}")
    for b, label in (("gss", "sep.Gss"), ("post", "sep.PostFilter")):
        o, n = best["old", b] / t_total * 1e3, best["new", b] / t_total * 1e3
        print(f"{label:22s} {o:8.3f} {n:8.3f} {o / n:8.2f}x")
    o = (best["old", "gss"] + best["old", "post"]) / t_total * 1e3
    n = (best["new", "gss"] + best["new", "post"]) / t_total * 1e3
    print(f"{'Gss + PostFilter':22s} {o:8.3f} {n:8.3f} {o / n:8.2f}x")
    for i, label in enumerate(("separated", "postfiltered")):
        a, b = outs["old"][i], outs["new"][i]
        rms = float(np.sqrt(np.mean(np.abs(a) ** 2))) or 1.0
        print(f"{label}: bit-identical {np.array_equal(a, b)}, max |difference| / RMS {np.abs(a - b).max() / rms:.1e}")


def best_time(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--sources", type=int, default=2)
    ap.add_argument("--array", default="cube8")
    ap.add_argument("--rate", type=float, default=48000)
    ap.add_argument("--frame-length", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline-frames", type=int, default=3, help="frames for the slow per-bin baselines")
    ap.add_argument("--taps", help="taps .npz of a graph run with stft.spectra, track.tracks (and noise.noise)")
    ap.add_argument("--against", metavar="REV", help="also time the blocks of this git revision, side by side")
    args = ap.parse_args()

    arr = MicArray.from_param(args.array)
    n, fs = args.frame_length, args.rate
    noise = None
    if args.taps:
        with np.load(args.taps) as taps:
            x, trk = taps["stft.spectra"], taps["track.tracks"]
            noise = taps["noise.noise"] if "noise.noise" in taps.files else None
        x, trk = x[:args.frames], trk[:args.frames]
        noise = None if noise is None else noise[:args.frames]
        n = 2 * (x.shape[-1] - 1)
        args.sources = trk.shape[1]
    else:
        x, trk = scene(arr, args.sources, args.frames, fs, n)
    t_total = x.shape[0]
    meta = StreamMeta(sample_rate=fs, hop=n // 2, frame_length=n, window="power_complementary", array=arr)
    if args.against:
        print(f"{arr.name}: {t_total} frames, {np.mean((trk[:, :, 0] >= 0).sum(axis=1)):.2f} sources on "
              f"average in {trk.shape[1]} slots; working tree against {args.against}, best of {args.repeat}")
        side_by_side(revision_blocks(args.against), x, trk, noise, meta, args.repeat)
        return
    frame_rate = fs / (n // 2)
    print(f"{arr.name}: M={arr.count}, {fs / 1000:g} kHz, N={n} (K={n // 2 + 1}), {args.sources} sources, "
          f"{t_total} frames; {frame_rate:.1f} frames/s, real-time budget {1000 / frame_rate:.2f} ms/frame")

    rows = []
    sep = {}

    def run(name, block, inputs):
        def go():
            sep[name] = run_block(block, inputs, meta, batch=64)
        rows.append((name, best_time(go, args.repeat) / t_total * 1e3))

    run("sep.Gss", Gss(), {"spectra": x, "tracks": trk})
    run("sep.Mvdr", Mvdr(), {"spectra": x, "tracks": trk})
    run("sep.DelayAndSum", DelayAndSum(), {"spectra": x, "tracks": trk})
    run("sep.PostFilter", PostFilter(), {"separated": sep["sep.Gss"]["separated"], "tracks": trk})

    # Baselines: the same equations bin by bin, on the first frames, compared with the blocks.
    defaults = Gss()
    st = Steering(arr.positions, fs, n, defaults.speed_of_sound, defaults.near_field)
    nb = args.baseline_frames
    y_ref = np.zeros((nb, args.sources, n // 2 + 1), np.complex64)

    def gss_baseline():
        g = GeometricSourceSeparation(st, args.sources, defaults.mu, defaults.j1_weight, defaults.regularization)
        a_n = np.float32(defaults.norm_smoothing)
        power = None
        for t in range(nb):
            a = st.vectors(trk[t, :, 1:4])
            if t == 0:
                g.w[:] = g.initial_rows(a)
            nx = (np.abs(x[t]) ** 2).sum(axis=0) / arr.count
            power = nx if power is None else a_n * power + (1 - a_n) * nx
            y_ref[t] = adapt_per_bin(g.w, a, x[t], g.mu, g.j1_weight, g.regularization, power)
        y_ref[:, :, 0] = y_ref[:, :, 0].real                 # the block makes DC and Nyquist real
        y_ref[:, :, -1] = y_ref[:, :, -1].real
    t_gss_ref = best_time(gss_baseline, 1) / nb * 1e3
    gain_ref = np.zeros_like(y_ref, dtype=np.float32)

    def pf_baseline():
        pf = MultiSourcePostFilter(args.sources, n // 2 + 1, frame_rate)
        state: dict = {}
        for t in range(nb):
            gain_ref[t] = postfilter_per_bin(pf, sep["sep.Gss"]["separated"][t], state)
    t_pf_ref = best_time(pf_baseline, 1) / nb * 1e3
    d_gss = np.abs(y_ref - sep["sep.Gss"]["separated"][:nb]).max() / np.abs(y_ref).max()
    d_pf = np.abs(gain_ref - sep["sep.PostFilter"]["gain"][:nb]).max()

    print(f"\n{'block':22s} {'CPU ms/frame':>12s} {'per-bin baseline':>17s} {'speed-up':>9s}")
    base = {"sep.Gss": t_gss_ref, "sep.PostFilter": t_pf_ref}
    for name, ms in rows:
        b = base.get(name)
        extra = f"{b:14.2f} ms {b / ms:8.0f}x" if b else ""
        print(f"{name:22s} {ms:12.3f} {extra}")
    total = dict(rows)["sep.Gss"] + dict(rows)["sep.PostFilter"]
    print(f"{'Gss + PostFilter':22s} {total:12.3f}   ({total / (1000 / frame_rate):.3f} of real time; "
          f"budget 0.5 ms)")
    print(f"\nbaselines agree with the blocks: GSS output rel. diff {d_gss:.1e}, post-filter gain diff {d_pf:.1e}")


if __name__ == "__main__":
    main()
