"""The ``flowears simulate`` subcommand."""

from __future__ import annotations

import argparse
import json
import sys
import time

from flowears.sim.scene import SceneError


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``simulate`` to a ``flowears`` argument parser's subcommands (sets ``func``)."""
    p = subparsers.add_parser(
        "simulate", help="simulate a scene file: microphone signals, source images, ground truth",
        description="Simulate a scene (room, array, moving sources, noise; format in docs/simulate.md) into "
                    "DIR: mixture.wav, sources/<name>_{dry,reverberant,direct}.wav and truth.json. With --suite, "
                    "generate a randomized suite of scenes from its seed and simulate each (cached) into "
                    "DIR/<id>/, with the index DIR/suite.json.")
    p.add_argument("scene", nargs="?", help="scene file (YAML), e.g. tests/scenes/static.yaml")
    p.add_argument("--suite", metavar="NAME",
                   help="a scene suite instead of a scene: dev, test, smoke (suites/NAME.yaml) or a suite file")
    p.add_argument("--count", type=int, default=None, metavar="N",
                   help="with --suite: the first N scenes instead of the suite file's count")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="with --suite: scenes simulated at once")
    p.add_argument("--no-simulate", action="store_true",
                   help="with --suite: write the scene files and the index only")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--seed", type=int, default=None, help="noise seed (default: the scene's seed)")
    p.add_argument("--raw", action="store_true",
                   help="also write mixture.raw (ManyEars: interleaved int16 little-endian)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``flowears simulate``; errors are one line on stderr and exit code 2."""
    if (args.scene is None) == (args.suite is None):
        print("flowears simulate: error: give a scene file or --suite NAME, one of them", file=sys.stderr)
        return 2
    if args.suite is not None:
        return run_suite(args)
    if args.count is not None or args.jobs != 1 or args.no_simulate:
        print("flowears simulate: error: --count, --jobs and --no-simulate go with --suite", file=sys.stderr)
        return 2
    try:
        from flowears.sim.generate import simulate
    except ImportError as exc:
        print(f"flowears simulate: error: {exc} (pip install pyroomacoustics)", file=sys.stderr)
        return 2
    log = None if args.quiet else (lambda msg: print(f"  {msg}", file=sys.stderr))
    try:
        res = simulate(args.scene, args.out, seed=args.seed, raw=args.raw, log=log)
    except SceneError as exc:
        print(f"flowears simulate: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError, ImportError) as exc:
        print(f"flowears simulate: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flowears simulate: interrupted", file=sys.stderr)
        return 130
    if not args.quiet:
        t = res.timings
        print(f"wrote {res.mixture} ({res.truth_data['duration']:g} s, {len(res.truth_data['array']['positions'])} "
              f"channels, {res.truth_data['sample_rate']} Hz), {res.truth} and sources/ in {t['total']:.1f} s")
    return 0


def run_suite(args: argparse.Namespace) -> int:
    """``flowears simulate --suite NAME -o DIR``: exit 0 when every scene simulated, 1 when some failed."""
    from flowears.sim.suite import load_suite
    from flowears.sim.suite import run_suite as simulate_suite

    if args.raw or args.seed is not None:
        print("flowears simulate: error: --raw and --seed do not go with --suite (a suite file sets its seeds)",
              file=sys.stderr)
        return 2
    if args.jobs < 1 or (args.count is not None and args.count < 1):
        print("flowears simulate: error: --jobs and --count must be at least 1", file=sys.stderr)
        return 2
    log = None if args.quiet else (lambda msg: print(f"  {msg}", file=sys.stderr))
    t0 = time.perf_counter()
    try:
        spec = load_suite(args.suite, count=args.count)
        index = simulate_suite(spec, args.out, jobs=args.jobs, simulate=not args.no_simulate, log=log)
    except SceneError as exc:
        print(f"flowears simulate: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"flowears simulate: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flowears simulate: interrupted", file=sys.stderr)
        return 130
    scenes = json.loads(index.read_text())["scenes"]
    failed = [e for e in scenes if e["status"] == "error"]
    for e in failed:
        print(f"flowears simulate: error: {e['id']}: {e['error']}", file=sys.stderr)
    if not args.quiet:
        print(f"wrote {len(scenes)} scenes of suite {spec.name!r} and {index} in {time.perf_counter() - t0:.1f} s"
              + (f" ({len(failed)} failed)" if failed else ""))
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point (``python -m flowears.sim``)."""
    parser = argparse.ArgumentParser(prog="flowears")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["simulate", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)
