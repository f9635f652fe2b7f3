"""``flowears batch GRAPH INPUT... -o OUT``: a graph over many inputs and sweep points, on Dask distributed."""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

HELP = "run a graph over many inputs and parameter points (Dask), one table of results"
EPILOG = """\
examples:
  flowears batch graphs/passthrough.yaml rec/*.wav -o out/batch
  flowears batch graphs/manyears.yaml scenes/* --sweep loc.count=2,4 --sweep track.delete_time=0.35,0.5 -o out/sweep
  flowears batch graphs/manyears.yaml scenes/smoke/suite.json -o out/smoke --workers 2   (flowears simulate --suite)
  flowears batch graphs/manyears.yaml scenes/* -o out/big --scheduler tcp://host:8786

OUT/results.csv: one row per run; OUT/summary.md: mean and worst per sweep point; OUT/metrics.png;
OUT/runs/<input>--<sweep point>/: what `flowears run` writes. A rerun of the same command keeps the complete
runs and does the rest. docs/batch.md describes every column.
"""


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``batch`` subcommand (its handler is the ``func`` default)."""
    from flowears.cli import _add_graph_options, _positive_int, whole_number

    p = subparsers.add_parser("batch", help=HELP, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
                              description=textwrap.dedent("""\
        Run a graph on every input (audio files; scene folders from `flowears simulate`, whose runs are
        scored as by `flowears eval`; suite index files) and every point of the sweep grid, one run folder
        each, on a Dask LocalCluster (one single-thread worker process per core) or an existing cluster."""))
    _add_graph_options(p)
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="audio file, scene folder (truth.json) or suite index")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="batch folder (new, empty, or an earlier "
                                                                       "batch of the same command to resume)")
    p.add_argument("--sweep", action="append", metavar="BLOCK.PARAM=V1,V2",
                   help="values of a block parameter (or of a graph argument: NAME=V1,V2); repeatable: every "
                        "combination runs")
    p.add_argument("--workers", type=_positive_int, metavar="N", help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:8786) instead of "
                                                          "a local cluster; workers need flowears and the files")
    p.add_argument("--retries", type=whole_number(0), default=2,
                   help="times a run is given to another worker when its worker dies (default 2)")
    p.add_argument("--no-audio", action="store_true", help="score without the separation metrics (faster)")
    p.add_argument("--excerpt", type=float, metavar="S", help="seconds of audio scored per source (eval's default: 4)")
    p.add_argument("--seconds", type=float, help="stop each run after this many seconds of input")
    p.add_argument("--batch", type=_positive_int, default=64, help="frames per block call (default 64)")
    p.add_argument("--overwrite", action="store_true",
                   help="redo the runs of an earlier batch in OUT made with other settings")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress or summary")
    p.set_defaults(func=cmd_batch)
    return p


def cmd_batch(ns: argparse.Namespace) -> int:
    """Handler of ``flowears batch``: 0 when every run is complete, 1 when one is not, 2 for a usage error."""
    from flowears.batch.engine import BatchError, BatchSettings, run_batch
    from flowears.batch.plan import SweepError, parse_sweep
    from flowears.cli import _pairs

    if ns.seconds is not None and not ns.seconds > 0:
        print(f"flowears batch: error: --seconds {ns.seconds:g}: give a duration above 0 seconds", file=sys.stderr)
        return 2
    eval_options = {} if not ns.no_audio else {"audio": False}
    if ns.excerpt is not None:
        eval_options["excerpt_s"] = ns.excerpt
    try:
        settings = BatchSettings(Path(ns.graph).resolve(), ns.inputs, Path(ns.out).resolve(),
                                 parse_sweep(ns.sweep), _pairs(ns.arg, "-a"), _pairs(ns.sets, "--set"),
                                 workers=ns.workers, scheduler=ns.scheduler, retries=ns.retries,
                                 eval_options=eval_options, seconds=ns.seconds, batch=ns.batch,
                                 overwrite=ns.overwrite, quiet=ns.quiet)
        report = run_batch(settings)
    except (BatchError, SweepError) as exc:
        print(f"flowears batch: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:  # dask or distributed missing
        print(f"flowears batch: error: {exc}\n    hint: pip install dask distributed", file=sys.stderr)
        return 2
    return 0 if report.count("complete") == len(report.rows) else 1
