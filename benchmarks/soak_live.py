"""A long live run: a scene's mixture looped into the ManyEars graph through a JACK server, for minutes.

Run: ``python benchmarks/soak_live.py --minutes 10 [--processes 2] [--scene tests/scenes/static.yaml]
[--array uma16]``.

Starts ``jackd`` on the dummy driver (48 kHz, 512-frame periods, 8 in / 8 out; no sound card), plays the
scene's simulated mixture in a loop from a JACK client of this script, and runs ``graphs/manyears.yaml`` live
from ``profile:jack_dummy8`` for the given time.  Every ``--every`` seconds it samples the process's resident
memory; at the end it prints the live report (real-time factor, per-hop processing median and 99th
percentile, latency, overflows, dropped frames), the memory at start and end, the ids tracked, and checks
that every output file is complete.  With ``--array`` (another array file than the scene's cube8, e.g. the
16-microphone uma16) the scene is simulated for that array, the server gets as many ports as it has
microphones, and the graph reads the server's ``system`` device with that many channels.  The server and
the player run in this script's process and the graph in a child process of its own, so that
``--processes`` can fork pipeline stages there (the memory is then sampled only at the start and the end:
a sampling thread would keep the run from forking).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import soundfile as sf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "live"))


def rss_mb() -> float:
    """Resident memory of this process, MB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def start_jackd(name: str, channels: int = 8) -> subprocess.Popen:
    env = dict(os.environ, JACK_NO_AUDIO_RESERVATION="1")
    proc = subprocess.Popen(["jackd", "-n", name, "--no-realtime", "-d", "dummy", "-r", "48000", "-p", "512",
                             "-C", str(channels), "-P", str(channels)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    ok = subprocess.run(["jack_wait", "-s", name, "-w", "-t", "10"], env=env, capture_output=True, text=True)
    if ok.returncode != 0 or proc.poll() is not None:
        proc.kill()
        raise SystemExit(f"jackd did not start: {ok.stdout} {proc.stderr.read().decode(errors='replace')}")
    time.sleep(0.2)
    return proc


def run_child(ns: argparse.Namespace) -> None:
    """The live run itself, in a process of its own (no player threads in it, so stages can fork)."""
    import flowears

    out = Path(ns.out)
    memory: list[tuple[float, float]] = [(0.0, rss_mb())]
    done = threading.Event()

    def sample() -> None:
        t0 = time.monotonic()
        while not done.wait(ns.every):
            memory.append((time.monotonic() - t0, rss_mb()))

    report = io.StringIO()
    t0 = time.perf_counter()
    try:
        if ns.processes in (None, 1):  # a sampling thread would keep a staged run from forking
            threading.Thread(target=sample, daemon=True).start()
        if ns.array == "cube8":
            args, sets = {"input": "profile:jack_dummy8"}, {}
        else:  # the server's system device, as many channels as the array has microphones
            args = {"input": "device:system@jack", "array": ns.array}
            sets = {"src.device_options": {"channels": ns.channels}}
        result = flowears.run(ROOT / "graphs" / "manyears.yaml", args=args, sets=sets, output_dir=out,
                              stream=report, processes=ns.processes, max_frames=int(ns.minutes * 60 * 48000 / 512))
    finally:
        done.set()
    memory.append((time.perf_counter() - t0, rss_mb()))
    (out / "soak.json").write_text(json.dumps({"wall": time.perf_counter() - t0, "live": result.live,
                                               "stages": result.stages, "memory": memory,
                                               "report": report.getvalue()}, default=str))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--scene", default=str(ROOT / "tests" / "scenes" / "static.yaml"))
    parser.add_argument("--processes", type=int, default=None)
    parser.add_argument("--every", type=float, default=10.0, help="seconds between memory samples")
    parser.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    parser.add_argument("--array", default="cube8", help="array of the run (the scene is simulated for it)")
    parser.add_argument("--channels", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ns = parser.parse_args()
    if ns.child:
        run_child(ns)
        return

    from flowears.evaluate.regression import simulated

    out = Path(ns.out or tempfile.mkdtemp(prefix="flowears-soak-"))
    scene = Path(ns.scene)
    if ns.array != "cube8":
        text = scene.read_text()
        scene = out.parent / f"{out.name}_{ns.array}.yaml"
        scene.write_text(text.replace("file: cube8", f"file: {ns.array}", 1))
    mixture, _ = sf.read(simulated(scene) / "mixture.wav", dtype="float32")
    ns.channels = mixture.shape[1]
    name = f"flowears-soak-{os.getpid()}"
    os.environ.update(JACK_DEFAULT_SERVER=name, JACK_NO_START_SERVER="1", JACK_NO_AUDIO_RESERVATION="1")
    server = start_jackd(name, ns.channels)
    try:
        from scenarios import Player

        player = Player(mixture)
        try:
            cmd = [sys.executable, __file__, "--child", "--minutes", str(ns.minutes), "--every", str(ns.every),
                   "--out", str(out), "--array", ns.array, "--channels", str(ns.channels)] + (
                ["--processes", str(ns.processes)] if ns.processes else [])
            child = subprocess.run(cmd, capture_output=True, text=True)
        finally:
            # a wedged server (the dummy driver without real-time scheduling on a loaded machine) never answers
            # the player's deactivation: give up on it after a few seconds, the report still comes
            closing = threading.Thread(target=player.close, daemon=True)
            closing.start()
            closing.join(5.0)
    finally:
        server.terminate()
        try:
            server.wait(5)
        except subprocess.TimeoutExpired:
            server.kill()
    if child.returncode != 0:
        raise SystemExit(f"the live run failed ({child.returncode}):\n{child.stderr[-3000:]}")
    got = json.loads((out / "soak.json").read_text())
    live = got["live"] or {}
    mic = live.get("sources", {}).get("src", {})
    ids = set()
    lines = 0
    with open(out / "tracks.jsonl") as f:
        for line in f:
            lines += 1
            ids.update(s["id"] for s in json.loads(line)["sources"])
    wavs = sorted((out / "separated").glob("*.wav")) + sorted((out / "postfiltered").glob("*.wav"))
    lengths = sorted({sf.info(w).frames for w in wavs})
    stages = live.get("stages_processing_ms_median")
    print(f"soak: {live.get('audio_seconds', 0):.0f} s of audio live in {got['wall']:.0f} s, "
          f"{len(got['stages'])} process(es)" + (f" (stages {' | '.join(f'{m:.2f}' for m in stages)} ms)"
                                                  if stages else ""))
    print(f"  RTF {live.get('real_time_factor', 0):.3f}, per hop median {live.get('processing_ms_median', 0):.2f} "
          f"ms, p99 {live.get('processing_ms_p99', 0):.2f} ms (hop {live.get('hop_ms', 0):.1f} ms), hops over "
          f"budget {live.get('hops_over_budget')}, latency {live.get('latency_ms', 0):.0f} ms")
    print(f"  overflows {mic.get('overflows')}, dropped frames {mic.get('dropped_frames')}, "
          f"player xruns {player.xruns}")
    rss = np.array([m for _, m in got["memory"]])
    print(f"  memory of the run's process: {rss[0]:.0f} MB before, {rss[min(1, len(rss) - 1)]:.0f} MB at the "
          f"first sample, {rss[-1]:.0f} MB at the end (max {rss.max():.0f}, {len(rss)} samples)")
    print(f"  {lines} frames in tracks.jsonl, {len(ids)} ids; {len(wavs)} WAV files of {lengths} samples")
    for w in live.get("warnings", [])[:3]:
        print(f"  warning: {w}")
    print(f"  outputs in {out}")


if __name__ == "__main__":
    main()
