"""The ``flowears`` command."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
import textwrap
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flowears.diagnostics import GraphError
from flowears.yamlpos import parse_scalar

DESCRIPTION = """\
flowears runs robot-audition graphs: YAML files of typed blocks (localization,
tracking, separation...) wired together.

  flowears run graphs/manyears.yaml            run the ManyEars graph on the demo input
  flowears run graphs/manyears.yaml -a input=rec.wav -o out/rec
  flowears check my.yaml                       report every problem of a graph file
  flowears blocks                              list block types; flowears blocks loc.SrpPhat for one
  flowears draw graphs/manyears.yaml -o g.svg  draw a graph
"""

# Subcommands that live with their domain; each module has register(subparsers).
EXTRA_COMMANDS = ("flowears.sim.cli", "flowears.evaluate.cli", "flowears.plot.cli", "flowears.live_cli",
                  "flowears.batch.cli", "flowears.monitor.cli")


def _pairs(items: list[str] | None, flag: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or not key:
            print(f"flowears: error: {flag} {item!r}: write {flag} name=value", file=sys.stderr)
            raise SystemExit(2)
        out[key.strip()] = parse_scalar(value)
    return out


def _add_graph_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("graph", help="graph file (YAML)")
    p.add_argument("-a", "--arg", action="append", metavar="NAME=VALUE",
                   help="set a graph argument (see the graph's args:), e.g. -a input=rec.wav")
    p.add_argument("--set", action="append", metavar="BLOCK.PARAM=VALUE", dest="sets",
                   help="override a block parameter, e.g. --set loc.count=2")


def _add_overlay_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--overlay", metavar="FILE",
                   help="apply an overlay file of parameter values (the monitor's 'save'); --set wins over it")


def _graph_sets(ns: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``block.param`` overrides of ``--overlay`` and ``--set``, and where the overlay's are written."""
    sets: dict[str, Any] = {}
    positions: dict[str, Any] = {}
    if getattr(ns, "overlay", None):
        from flowears.monitor.overlay import read_overlay

        sets, positions = read_overlay(ns.overlay)
    given = _pairs(ns.sets, "--set")
    for key in given:
        positions.pop(key, None)
    return {**sets, **given}, positions


@dataclass
class RunOutcome:
    """How one run into a run folder ended (what ``flowears run`` reports and ``flowears batch`` records).

    Attributes
    ----------
    status : {"complete", "interrupted", "failed"}
        As written in ``run.json``.
    exit_code : int
        What ``flowears run`` exits with: 0, 128 + the signal, or 1.
    error : str or None
        The failed run's error.
    result : flowears.scheduler.RunResult or None
        None when the run failed.
    checked : flowears.check.CheckedGraph
    tap_file : pathlib.Path or None
        Where the taps went.
    """

    status: str
    exit_code: int
    error: str | None
    result: Any
    checked: Any
    tap_file: Path | None = None


def execute_run(graph: str, args: dict[str, Any], sets: dict[str, Any], outdir: Path, *, overwrite: bool = False,
                taps: list[str] | tuple[str, ...] = (), tap_file: str | Path | None = None, batch: int = 64,
                processes: int | None = None, seconds: float | None = None, progress: bool | None = False,
                log: Callable[[str], None] | None = None, contained: bool = False,
                set_pos: dict[str, Any] | None = None, monitor: tuple[str, int] | None = None,
                pace: bool = False, overlay: str | None = None) -> RunOutcome:
    """Load a graph and run it into the run folder ``outdir`` with its ``run.json``: ``flowears run``'s work.

    The run-folder rules (:mod:`flowears.outputs`) are checked before anything is written.

    Parameters
    ----------
    graph : str
        The graph file, as recorded in ``run.json``.
    args, sets : dict
        Graph arguments and ``block.param`` overrides.
    outdir : pathlib.Path
        The run folder.
    overwrite : bool
        Replace an earlier run in ``outdir`` (and existing outputs outside it).
    taps, tap_file, batch, processes : see :func:`flowears.api.run`
        ``tap_file`` defaults to ``outdir/taps.npz`` when there are taps.
    seconds : float, optional
        Stop after this many seconds of input (above 0; the caller checks).
    progress : bool or None
        The progress bar: None on a terminal only.
    log : callable, optional
        Told that the run starts (after ``run.json`` is written).
    contained : bool
        Refuse outputs outside ``outdir`` (``flowears batch``: runs must not share a file).
    set_pos : dict, optional
        Where some ``sets`` were written (an overlay file), for messages.
    monitor : (str, int), optional
        Serve the monitor page on this host and port while running (:mod:`flowears.monitor`); its
        address is printed (always, even when ``log`` is None).  The run then stays in one process.
    pace : bool
        Read a file input no faster than real time.
    overlay : str, optional
        The overlay file ``sets`` came from, recorded in ``run.json``.

    Raises
    ------
    flowears.diagnostics.GraphError
        The graph does not load or check.
    flowears.outputs.OutputError
        An output would lose data or cannot be written; nothing was written.
    """
    from flowears import api
    from flowears.outputs import OutputError, PlannedOutput, planned_outputs, prepare_run_folder, run_inputs
    from flowears.runinfo import RunRecord
    from flowears.scheduler import RunError

    checked = api.load(graph, args, sets, set_pos)
    hub = server = None
    if monitor is not None:   # before anything is written: an address in use leaves the folder as it was
        from flowears.monitor.run import start_monitor, stop_monitor

        hub, server = start_monitor(checked, graph, sets, *monitor)
    status = "failed"
    try:
        tap_file = Path(tap_file) if tap_file else (outdir / "taps.npz" if taps else None)
        outputs = planned_outputs(checked, outdir)
        if tap_file is not None:
            outputs.append(PlannedOutput("(run)", "--tap-file", Path(tap_file).resolve(), "file", None))
        if contained:
            folder = Path(os.path.abspath(outdir))
            outside = [o.describe() for o in outputs if o.path != folder and folder not in o.path.parents]
            if outside:
                raise OutputError(f"{', '.join(outside)} would be written outside the run folder, by every run "
                                  f"of the batch; give the graph relative output paths")
        prepare_run_folder(outdir, outputs, run_inputs(checked), overwrite=overwrite)
        max_frames = None
        if seconds is not None:
            src = checked.out_specs[checked.sources[0]]
            meta = next(iter(src.values())).meta
            max_frames = max(1, int(seconds * meta.sample_rate / meta.hop))
        record = RunRecord(outdir, graph, args, sets, checked)
        if overlay:
            record.info["overlay"] = str(overlay)
        record.started()
        if hub is not None:
            hub.on_tuned = record.tuned   # each applied change goes into run.json at once
        if log is not None:
            log(f"flowears: running {graph}; outputs in {outdir}/")
        try:
            result = api.run(checked, taps=taps, batch=batch, output_dir=outdir, progress=progress,
                             tap_file=tap_file, max_frames=max_frames, processes=processes, pace=pace,
                             observer=hub)
            status = "interrupted" if result.interrupted else "complete"
        except RunError as exc:
            record.failed(str(exc))
            return RunOutcome("failed", 1, str(exc), None, checked, tap_file)
        except BaseException as exc:
            record.failed(f"{type(exc).__name__}: {exc}")
            raise
    finally:
        if server is not None:
            cost = stop_monitor(hub, server, status)
            if status != "failed":
                record.info["monitor"] = cost
    record.finished(result)
    if result.interrupted:
        return RunOutcome("interrupted", 128 + int(result.stop_signal), None, result, checked, tap_file)
    return RunOutcome("complete", 0, None, result, checked, tap_file)


def _say(message: str) -> None:
    print(message, file=sys.stderr)


def cmd_run(ns: argparse.Namespace) -> int:
    from flowears.outputs import OutputError

    if ns.seconds is not None and not ns.seconds > 0:  # before anything is read or written
        return _usage(f"--seconds {ns.seconds:g}: give a duration above 0 seconds, or leave it out to run "
                      f"the whole input")
    if ns.monitor is not None and ns.processes is not None and ns.processes > 1:
        return _usage(f"--monitor runs the graph in one process (the page tunes and reads its blocks there); "
                      f"leave out --processes {ns.processes}")
    args = _pairs(ns.arg, "-a")
    sets, set_pos = _graph_sets(ns)
    if ns.record:
        sets.update(_record_sets(ns.graph, args, sets, ns.record))
    outdir = Path(ns.outdir) if ns.outdir else Path("out") / Path(ns.graph).stem
    try:
        outcome = execute_run(ns.graph, args, sets, outdir, overwrite=ns.overwrite, taps=ns.tap or [],
                              tap_file=ns.tap_file, batch=ns.batch, processes=ns.processes, seconds=ns.seconds,
                              progress=None if not ns.quiet else False, log=None if ns.quiet else _say,
                              set_pos=set_pos, monitor=ns.monitor, pace=ns.pace, overlay=ns.overlay)
    except OutputError as exc:
        print(f"flowears: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:   # the monitor's address cannot be used
        if ns.monitor is None:
            raise
        return _usage(f"--monitor {ns.monitor[0]}:{ns.monitor[1]}: {exc.strerror or exc}")
    if outcome.status == "failed":
        print(f"flowears: error: {outcome.error}", file=sys.stderr)
        return 1
    result = outcome.result
    if ns.profile:
        print(result.profile_table())
    if not ns.quiet:
        state = "interrupted after" if result.interrupted else "done:"
        if result.live:  # live runs last as long as the audio: the processing time is what tells
            rtf = f"processing real-time factor {result.live['real_time_factor']:.3f}"
        else:
            rtf = f"real-time factor {result.real_time_factor:.3f}"
        print(f"flowears: {state} {result.audio_seconds:.2f} s of audio in {result.wall_seconds:.2f} s ({rtf})",
              file=sys.stderr)
        if outcome.tap_file:
            print(f"flowears: taps saved to {outcome.tap_file}", file=sys.stderr)
    return outcome.exit_code


def _usage(message: str) -> int:
    print(f"flowears: error: {message}", file=sys.stderr)
    return 2


def _record_sets(graph: str, args: dict, sets: dict, record: str) -> dict:
    from flowears import api

    checked = api.load(graph, args, sets)
    devices = [b for b in checked.sources if "record" in checked.blocks[b].params]
    if not devices:
        print("flowears: error: --record needs a sound-card source (io.DeviceSource); this graph reads a file",
              file=sys.stderr)
        raise SystemExit(2)
    return {f"{b}.record": record for b in devices}


def cmd_check(ns: argparse.Namespace) -> int:
    from flowears import api
    from flowears.diagnostics import Collector
    from flowears.outputs import check_outputs

    sets, set_pos = _graph_sets(ns)
    checked = api.load(ns.graph, _pairs(ns.arg, "-a"), sets, set_pos)
    errors = Collector()
    check_outputs(checked, Path(ns.outdir) if ns.outdir else Path("out") / Path(ns.graph).stem, errors)
    errors.raise_if_any()
    n, e = len(checked.blocks), len(checked.graph.edges)
    print(f"{ns.graph}: ok ({n} blocks, {e} connections)")
    if ns.verbose:
        for b in checked.order:
            for port, spec in checked.out_specs[b].items():
                m = spec.meta
                print(f"  {b}.{port}: {spec.kind}[T, {', '.join(map(str, spec.shape))}] "
                      f"{getattr(spec.dtype, 'name', spec.dtype)}  fs={m.sample_rate} hop={m.hop} "
                      f"N={m.frame_length} delay={m.delay}")
    return 0


def cmd_blocks(ns: argparse.Namespace) -> int:
    from flowears.reference import block_summary, block_text
    from flowears.registry import UnknownBlockType, library_blocks, resolve

    if ns.type:
        try:
            cls = resolve(ns.type, Path.cwd())
        except UnknownBlockType as exc:
            print(f"flowears: error: {exc}" + (f"\n    hint: {exc.hint}" if exc.hint else ""), file=sys.stderr)
            return 2
        print(block_text(cls))
        return 0
    for name, cls in library_blocks().items():
        print(f"{name:<24} {block_summary(cls)}")
    print("\n`flowears blocks TYPE` shows a block's ports and parameters.")
    return 0


def cmd_draw(ns: argparse.Namespace) -> int:
    from flowears import api
    from flowears.draw import draw

    sets, set_pos = _graph_sets(ns)
    checked = api.load(ns.graph, _pairs(ns.arg, "-a"), sets, set_pos)
    out = Path(ns.output or Path(ns.graph).with_suffix(".svg").name)
    draw(checked, out)
    print(f"wrote {out}")
    return 0


def cmd_schema(ns: argparse.Namespace) -> int:
    from flowears.reference import graph_schema

    text = json.dumps(graph_schema(), indent=2) + "\n"
    if ns.output:
        Path(ns.output).write_text(text)
        print(f"wrote {ns.output}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_reference(ns: argparse.Namespace) -> int:
    from flowears.reference import reference_markdown

    Path(ns.output).write_text(reference_markdown())
    print(f"wrote {ns.output}")
    return 0


CORE_COMMANDS = ("run", "check", "blocks", "draw", "schema", "reference")


def build_parser(extras: bool = True) -> argparse.ArgumentParser:
    """The command line; without ``extras``, only the core commands (the domains' modules are not imported)."""
    parser = argparse.ArgumentParser(prog="flowears", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    from flowears import __version__

    parser.add_argument("--version", action="version", version=f"flowears {__version__}")
    parser.add_argument("--debug", action="store_true", help="show Python tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="run a graph", description=textwrap.dedent("""\
        Run a graph file. A file input runs as fast as it can with a progress bar (on a terminal);
        a sound-card input runs live with a real-time report. Ctrl-C, SIGTERM and SIGHUP stop
        cleanly: every output file is complete, run.json says "interrupted", and the exit code is
        128 + the signal's number. Relative output paths of the graph go to the output folder (-o),
        which must be new, empty, or (with --overwrite) an earlier run's folder."""))
    _add_graph_options(p)
    p.add_argument("-o", "--outdir", help="output folder (default: out/<graph name>); a folder holding an "
                                           "earlier run is refused unless --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the earlier run in the output folder (the folder is emptied first) and "
                        "existing outputs outside it")
    p.add_argument("--tap", action="append", metavar="BLOCK.PORT",
                   help="record a port's frames to the taps file (repeatable)")
    p.add_argument("--tap-file", help="where to save taps (default: OUTDIR/taps.npz)")
    p.add_argument("--batch", type=_positive_int, default=64,
                   help="frames per block call for files (default 64)")
    p.add_argument("--processes", type=_positive_int, metavar="N",
                   help="pipeline stages for file inputs, one process each; results do not depend on it "
                        "(default: one per core, at most 4; live runs use one unless given)")
    p.add_argument("--profile", action="store_true", help="print time per block and the real-time factor")
    p.add_argument("--seconds", type=float, help="stop after this many seconds of input")
    p.add_argument("--record", metavar="FILE", help="save the raw sound-card input to FILE while running")
    p.add_argument("--monitor", metavar="[HOST:]PORT", type=_host_port,
                   help="serve the live monitor page on PORT (HOST 127.0.0.1 unless given; 0: any free port) "
                        "and print its address with the access token; the graph then runs in one process")
    p.add_argument("--pace", action="store_true",
                   help="read a file input at real-time speed (demos, watching a recording in the monitor)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress or summary")
    _add_overlay_option(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("check", help="check a graph without running it",
                       description="Load, expand and type-check a graph; report every problem with file:line:col, "
                                   "outputs that cannot be written or would overwrite an input included.")
    _add_graph_options(p)
    p.add_argument("-o", "--outdir", help="the output folder the run would use (default: out/<graph name>)")
    p.add_argument("-v", "--verbose", action="store_true", help="print every port's resolved type")
    _add_overlay_option(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("blocks", help="list block types, or show one",
                       description="List block types, or show a block's ports, parameters and docs.")
    p.add_argument("type", nargs="?", help="a block type, e.g. loc.SrpPhat or ./my_blocks.py:Gate")
    p.set_defaults(func=cmd_blocks)

    p = sub.add_parser("draw", help="draw a graph as SVG or PNG")
    _add_graph_options(p)
    p.add_argument("-o", "--output", help="output file, .svg or .png (default: <graph>.svg)")
    _add_overlay_option(p)
    p.set_defaults(func=cmd_draw)

    p = sub.add_parser("schema", help="print the JSON Schema of graph files (for editor completion)")
    p.add_argument("-o", "--output", help="write to this file instead of standard output")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("reference", help="write the block reference (Markdown) from the declarations")
    p.add_argument("-o", "--output", default="docs/reference.md", help="default: docs/reference.md")
    p.set_defaults(func=cmd_reference)

    for module in EXTRA_COMMANDS if extras else ():
        try:
            importlib.import_module(module).register(sub)
        except ImportError as exc:
            # A command whose module cannot load (a missing optional package) says so when used.
            name = module.rsplit(".", 2)[-2 if module.endswith(".cli") else -1].replace("_cli", "")
            name = {"sim": "simulate", "evaluate": "eval", "live": "devices"}.get(name, name)
            if name in sub.choices:
                continue
            p = sub.add_parser(name, help=f"(unavailable: {exc})", add_help=False)
            p.add_argument("rest", nargs=argparse.REMAINDER)
            p.set_defaults(func=_unavailable(name, exc))
    return parser


def whole_number(least: int):
    """An argparse ``type`` for whole numbers of at least ``least``, with the error a user can act on."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"needs a whole number, got {text!r}") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"needs a number of at least {least}, got {value}")
        return value

    return parse


_positive_int = whole_number(1)


def _host_port(text: str) -> tuple[str, int]:
    """``--monitor [HOST:]PORT``: ``8080``, ``0.0.0.0:8080``, ``[::1]:8080``."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]") if sep else "127.0.0.1"
    try:
        number = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"needs [HOST:]PORT, e.g. 8080 or 0.0.0.0:8080; got {text!r}") from None
    if not 0 <= number <= 65535 or not host:
        raise argparse.ArgumentTypeError(f"needs [HOST:]PORT with a port from 0 to 65535; got {text!r}")
    return host, number


class SignalExit(KeyboardInterrupt):
    """SIGTERM or SIGHUP outside a run's loop: unwinds like Ctrl-C (files closed), exit 128 + the signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_signal_exit(signum: int, frame: Any) -> None:
    raise SignalExit(signum)


def _unavailable(name: str, exc: ImportError):
    def run(ns: argparse.Namespace) -> int:
        print(f"flowears: error: the '{name}' command cannot load: {exc}\n"
              f"    hint: pip install -e '.[test]' installs every optional package", file=sys.stderr)
        return 2

    return run


def main(argv: list[str] | None = None) -> int:
    words = [w for w in (sys.argv[1:] if argv is None else argv) if not w.startswith("-")]
    # a core command does not import the other commands' modules (simulator, evaluation, batch: 0.1 s)
    parser = build_parser(extras=not words or words[0] not in CORE_COMMANDS)
    ns = parser.parse_args(argv)
    if not getattr(ns, "func", None):
        parser.print_help()
        return 0
    saved = {}
    if threading.current_thread() is threading.main_thread():
        # a run's loop handles these itself (finishing the batch); elsewhere they unwind like Ctrl-C
        saved = {getattr(signal, name): signal.signal(getattr(signal, name), _raise_signal_exit)
                 for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)}
        # Ctrl-C too, even when started with SIGINT ignored (a background job of a script): `kill -INT`
        # then stops a batch as it stops a run (whose scheduler installs its own handler regardless)
        saved[signal.SIGINT] = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return _main(ns)
    finally:
        for signum, handler in saved.items():
            signal.signal(signum, handler)


def _main(ns: argparse.Namespace) -> int:
    try:
        return int(ns.func(ns) or 0)
    except GraphError as exc:
        print(exc.format(), file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"flowears: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + int(signum)
    except BrokenPipeError:
        return 0
    except Exception as exc:
        if ns.debug:
            raise
        from flowears.block import BlockError
        from flowears.scheduler import RunError

        if isinstance(exc, BlockError | RunError | ValueError | OSError):
            print(f"flowears: error: {exc}", file=sys.stderr)
            return 1
        print(f"flowears: internal error: {type(exc).__name__}: {exc}\n"
              f"    run again with --debug for the traceback, and please report it", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
