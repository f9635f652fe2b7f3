"""``flowears monitor OUT``: the monitor page over a finished run folder, with a time slider."""

from __future__ import annotations

import argparse
import sys
import threading


def cmd_monitor(ns: argparse.Namespace) -> int:
    from flowears.monitor.replay import ReplayError, RunFolder
    from flowears.monitor.server import MonitorServer

    try:
        folder = RunFolder(ns.outdir)
    except ReplayError as exc:
        print(f"flowears: error: {exc}", file=sys.stderr)
        return 2
    host, port = ns.port
    server = MonitorServer(folder, host, port)
    try:
        url = server.start()
    except OSError as exc:
        print(f"flowears: error: --port {host}:{port}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"monitor: {url}", file=sys.stderr, flush=True)
    print("flowears: replaying the run; Ctrl-C stops serving", file=sys.stderr, flush=True)
    try:
        threading.Event().wait()   # until Ctrl-C, SIGTERM or SIGHUP (they raise here)
    finally:
        server.stop()
    return 0


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``flowears monitor`` to the command line."""
    from flowears.cli import _host_port

    p = subparsers.add_parser(
        "monitor", help="open a finished run folder in the monitor page (replay with a time slider)",
        description="Serve the monitor page over a run folder that flowears run wrote: its tracks, potential "
                    "sources, per-source audio and run.json (the tuning log included), with a time slider. "
                    "Prints the page's address with its access token. For a running graph, use "
                    "flowears run GRAPH --monitor PORT instead.")
    p.add_argument("outdir", metavar="OUT", help="the run folder (flowears run's -o; default out/<graph name>)")
    p.add_argument("--port", metavar="[HOST:]PORT", type=_host_port, default=("127.0.0.1", 8000),
                   help="where to serve (default 127.0.0.1:8000; 0: any free port)")
    p.set_defaults(func=cmd_monitor)
    return p
