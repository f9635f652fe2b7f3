"""flowears beside ManyEars C on the same input: CPU per audio second, in interleaved rounds, as ratios.

Run: ``python benchmarks/bench_peers.py --manyears-git GIT_DIR [--rounds 3] [--scene tests/scenes/static.yaml]``.

``GIT_DIR`` is a git dir holding the public ManyEars source (introlab/manyears; the one the search tool's
``fetch github:introlab/manyears`` returns). ManyEars C is built from it with
``../shared/bench/peers/build_manyears.sh`` into ``--build`` (outside the repository), together with the
harness there that runs the library's whole pipeline (preprocessing, beamformer on 2562 points, particle
filter, GSS, post-filter) on an 8-channel 48 kHz raw file. The scene is simulated once (10 s by default)
for the cube array and once for a 16-microphone array (uma16, the same room and talkers).

Every configuration runs as a process of its own: its CPU is user + sys of the whole process tree
(``os.wait4``: the forked pipeline stages included), start-up included, divided by the audio seconds.  The
rounds interleave the configurations, and each ratio is taken to ManyEars C's time in the same round (the
machine is shared: absolute times move with its load, ratios much less); the table gives the median ratio
and its range.  Also measured: ``flowears check graphs/manyears.yaml`` (CPU) and how long after its start a
live-path run writes its first line of ``tracks.jsonl`` (wall time).

``--bytecode`` compiles the trees' modules to bytecode first, as an installed package has them (this machine sets
PYTHONDONTWRITEBYTECODE=1, so that otherwise every run compiles every module it imports, about 0.1 CPU-s).

``--soak MINUTES`` adds a live run at batch 1 through a JACK dummy server (``benchmarks/soak_live.py``, the
16-microphone uma16, one process).
A benchmark, not a test: CI does not build ManyEars C.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILD_SCRIPT = ROOT.parent / "shared" / "bench" / "peers" / "build_manyears.sh"
GRAPH = ROOT / "graphs" / "manyears.yaml"


@dataclass
class Config:
    """One line of the table: a command (``{input}``, ``{out}`` filled per run) and the input it reads."""

    name: str
    command: list[str]
    input: str = "cube"                       # "cube" (8 mics) or "uma16"
    tree: Path = ROOT                         # the flowears source tree it runs from
    cpu: list[float] = field(default_factory=list)
    wall: list[float] = field(default_factory=list)


# ``flowears.blocks`` is the tree's ``blocks/`` folder (setup.py's package_dir), which PYTHONPATH alone does not
# map: an editable install maps it to the one tree it was made from, whichever tree ``flowears`` came from.  The
# commands run with this ``sitecustomize`` first on their path, which maps it to the ``blocks/`` beside the
# ``flowears`` imported, so that a baseline tree runs its own blocks.
BLOCKS_FINDER = """
import importlib.abc, importlib.util, os, sys


class _TreeBlocks(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        fe = sys.modules.get("flowears")
        if name != "flowears.blocks" or fe is None or not getattr(fe, "__file__", None):
            return None
        d = os.path.join(os.path.dirname(os.path.dirname(fe.__file__)), "blocks")
        init = os.path.join(d, "__init__.py")
        if not os.path.isfile(init):
            return None
        return importlib.util.spec_from_file_location(name, init, submodule_search_locations=[d])


sys.meta_path.insert(0, _TreeBlocks())
"""
_SHIM: list[Path] = []   # the folder holding that sitecustomize.py, once written


def tree_env(tree: Path) -> dict[str, str]:
    """The environment of a command that runs flowears from source tree ``tree``."""
    path = [str(tree)] + [str(p) for p in _SHIM]
    return dict(os.environ, PYTHONPATH=os.pathsep.join(path))


def run_timed(command: list[str], tree: Path = ROOT) -> tuple[float, float]:
    """CPU (user + sys of the process and its waited-for children) and wall seconds of one command."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(command, cwd=tree, env=tree_env(tree), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"bench_peers: {' '.join(command)} failed:\n{err[-2000:]}")
    return usage.ru_utime + usage.ru_stime, wall


def first_track_line(command: list[str], tracks: Path, tree: Path = ROOT, timeout: float = 60.0) -> float:
    """Wall seconds from starting ``command`` until ``tracks`` holds a whole line (the run then goes on to its end)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(command, cwd=tree, env=tree_env(tree), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        while time.perf_counter() - t0 < timeout:
            try:
                with open(tracks, "rb") as f:
                    if b"\n" in f.read(1 << 16):
                        return time.perf_counter() - t0
            except FileNotFoundError:
                pass
            if proc.poll() is not None:
                break
            time.sleep(0.002)
        return float("nan")
    finally:
        proc.wait()


def build_manyears(build: Path, git_dir: Path, script: Path) -> Path:
    if not script.is_file():
        raise SystemExit(f"bench_peers: no build script at {script} (--build-script)")
    subprocess.run(["bash", str(script), str(build), str(git_dir)], check=True)
    return build / "me_harness"


def simulate_inputs(scene: Path, work: Path) -> dict[str, Path]:
    """The scene for the cube (mixture.wav and ManyEars' mixture.raw) and the same scene for uma16."""
    from flowears.sim import simulate

    cube = work / "cube"
    simulate(scene, cube, raw=True)
    text = scene.read_text()
    uma = work / "scene_uma16.yaml"
    uma.write_text(text.replace("file: cube8", "file: uma16", 1))
    if uma.read_text() == text:
        raise SystemExit(f"bench_peers: {scene} does not name 'file: cube8' for its array")
    simulate(uma, work / "uma16")
    return {"cube": cube / "mixture.wav", "raw": cube / "mixture.raw", "uma16": work / "uma16" / "mixture.wav"}


def flowears_configs(work: Path, baseline: Path | None) -> list[Config]:
    from flowears.testing import swap_type

    pf_graph = work / "manyears_pf.yaml"
    pf_graph.write_text(swap_type(GRAPH.read_text(), "track", "track.ParticleFilter", "particles: 500"))
    # flowears run from a source tree by this interpreter (PYTHONPATH and the working folder: that tree)
    fe = [sys.executable, "-m", "flowears.cli", "run"]
    base = [str(GRAPH), "-a", "input={input}", "-o", "{out}", "--overwrite", "-q"]
    live = ["--batch", "1", "--processes", "1"]
    before = []
    if baseline is not None:
        old = [str(baseline / "graphs" / "manyears.yaml")] + base[1:]
        before = [Config(f"baseline ({baseline.name}): file, graph defaults", fe + old, tree=baseline),
                  Config(f"baseline ({baseline.name}): live path", fe + old + live, tree=baseline)]
    return before + [
        Config("file, graph defaults (Kalman, one stage per core)", fe + base),
        Config("file, --processes 1", fe + base + ["--processes", "1"]),
        Config("file, particle filter of 500 particles, --processes 1",
               fe + [str(pf_graph)] + base[1:] + ["--processes", "1"]),
        Config("live path: --batch 1 --processes 1", fe + base + live),
        Config("live path, particle filter of 500 particles", fe + [str(pf_graph)] + base[1:] + live),
        Config("live path, Q 8", fe + base + live + ["-a", "potentials=8"]),
        Config("live path, 16 microphones (uma16)", fe + base + live + ["-a", "array=uma16"], input="uma16"),
        Config("live path, 16 microphones and Q 8", fe + base + live + ["-a", "array=uma16", "-a", "potentials=8"],
               input="uma16"),
    ]


def audio_seconds(path: Path) -> float:
    import soundfile as sf

    info = sf.info(str(path))
    return info.frames / info.samplerate


def table(configs: list[Config], reference: Config, seconds: dict[str, float]) -> str:
    lines = ["| configuration | CPU-s per audio s (median) | ÷ ManyEars C, median (range) |", "| --- | --- | --- |"]
    ref = reference.cpu
    for c in [reference] + configs:
        per = [t / seconds[c.input] for t in c.cpu]
        ratios = [t / r for t, r in zip(c.cpu, ref)]
        ratio = "1" if c is reference else (f"**{statistics.median(ratios):.2f}** "
                                            f"({min(ratios):.2f}–{max(ratios):.2f})")
        lines.append(f"| {c.name} | {statistics.median(per):.3f} | {ratio} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--manyears-git", required=True, type=Path, help="git dir of the ManyEars source")
    parser.add_argument("--build", type=Path, default=Path(tempfile.gettempdir()) / "flowears-peers",
                        help="where ManyEars C is built (outside the repository)")
    parser.add_argument("--build-script", type=Path, default=BUILD_SCRIPT,
                        help="ManyEars C's build script (default: ../shared/bench/peers/build_manyears.sh)")
    parser.add_argument("--scene", type=Path, default=ROOT / "tests" / "scenes" / "static.yaml")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--baseline", type=Path, default=None,
                        help="another flowears source tree (e.g. a git worktree of an older commit) timed beside")
    parser.add_argument("--only", default="", help="comma-separated words: run only the configurations naming one")
    parser.add_argument("--bytecode", action="store_true",
                        help="compile each tree's flowears/ and blocks/ to bytecode first (__pycache__, as an "
                             "installed package has it): without it, a machine with PYTHONDONTWRITEBYTECODE=1 compiles "
                             "every module a run imports, in every run")
    parser.add_argument("--soak", type=float, default=0.0, metavar="MINUTES",
                        help="also a live soak through a JACK dummy server (benchmarks/soak_live.py)")
    ns = parser.parse_args()
    if ROOT in ns.build.resolve().parents or ns.build.resolve() == ROOT:
        raise SystemExit("bench_peers: build ManyEars C outside the repository (--build)")
    harness = build_manyears(ns.build, ns.manyears_git, ns.build_script)
    with tempfile.TemporaryDirectory(prefix="flowears-peers-") as tmp:
        work = Path(tmp)
        (work / "shim").mkdir()
        (work / "shim" / "sitecustomize.py").write_text(BLOCKS_FINDER)
        _SHIM[:] = [work / "shim"]
        t0 = time.perf_counter()
        inputs = simulate_inputs(ns.scene, work)
        print(f"inputs simulated in {time.perf_counter() - t0:.0f} s: {ns.scene.name}, cube8 and uma16")
        seconds = {"cube": audio_seconds(inputs["cube"]), "uma16": audio_seconds(inputs["uma16"])}
        manyears = Config("ManyEars C (its demo's cube settings, particle filter)",
                          [str(harness), str(inputs["raw"]), str(work / "me" / "run")])
        (work / "me").mkdir()
        configs = flowears_configs(work, ns.baseline.resolve() if ns.baseline else None)
        if ns.only:
            words = [w.strip().lower() for w in ns.only.split(",") if w.strip()]
            configs = [c for c in configs if any(w in c.name.lower() for w in words)]
        trees = [ROOT] + ([ns.baseline.resolve()] if ns.baseline else [])
        if ns.bytecode:
            for tree in trees:
                subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "flowears"), str(tree / "blocks")],
                               check=True, stdout=subprocess.DEVNULL)
            print("bytecode compiled in " + ", ".join(str(t) for t in trees))
        check_cpu: dict[Path, list[float]] = {t: [] for t in trees}
        first_line: dict[Path, list[float]] = {t: [] for t in trees}
        for r in range(ns.rounds):
            for c in [manyears] + configs:
                out = work / "out"
                shutil.rmtree(out, ignore_errors=True)
                cmd = [a.format(input=inputs[c.input], out=out) for a in c.command]
                cpu, wall = run_timed(cmd, c.tree)
                c.cpu.append(cpu)
                c.wall.append(wall)
            for tree in trees:
                graph = tree / "graphs" / "manyears.yaml"
                check_cpu[tree].append(run_timed([sys.executable, "-m", "flowears.cli", "check", str(graph)], tree)[0])
                out = work / "first"
                shutil.rmtree(out, ignore_errors=True)
                live = [sys.executable, "-m", "flowears.cli", "run", str(graph), "-a", f"input={inputs['cube']}",
                        "-o", str(out), "-q", "--batch", "1", "--processes", "1"]
                first_line[tree].append(first_track_line(live, out / "tracks.jsonl", tree))
            print(f"round {r + 1}/{ns.rounds}: ManyEars C {manyears.cpu[-1]:.2f} CPU-s, flowears "
                  + ", ".join(f"{c.cpu[-1]:.2f}" for c in configs), flush=True)
        print(f"\n{seconds['cube']:.1f} s of 8-channel 48 kHz audio ({ns.scene.name}; 16 microphones: uma16), "
              f"{ns.rounds} interleaved rounds, CPU = user + sys of the whole process tree, start-up included\n")
        print(table(configs, manyears, seconds))
        for tree in trees:
            label = "" if tree == ROOT else f" (baseline {tree.name})"
            print(f"\nflowears check graphs/manyears.yaml{label}: {statistics.median(check_cpu[tree]):.3f} CPU-s "
                  f"({min(check_cpu[tree]):.3f}–{max(check_cpu[tree]):.3f}); first line of tracks.jsonl on the live "
                  f"path {statistics.median(first_line[tree]):.2f} s after start "
                  f"({min(first_line[tree]):.2f}–{max(first_line[tree]):.2f})")
    if ns.soak:
        cmd = [sys.executable, str(ROOT / "benchmarks" / "soak_live.py"), "--minutes", str(ns.soak),
               "--processes", "1", "--array", "uma16"]
        print(f"\nlive soak ({ns.soak:g} min, JACK dummy server, 16 microphones, one process):", flush=True)
        subprocess.run(cmd, check=False)


if __name__ == "__main__":
    main()
