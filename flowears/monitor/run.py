"""The monitor beside ``flowears run``: start the page's server before the first batch, stop it after the last."""

from __future__ import annotations

import sys
import time
from typing import Any

from flowears.monitor.hub import RunHub
from flowears.monitor.server import UPDATE_PERIOD, MonitorServer
from flowears.runinfo import input_of

LINGER = 3 * UPDATE_PERIOD   # after the run, time for the pages to get the last frames and the final state


def start_monitor(checked: Any, graph: str, sets: dict, host: str, port: int) -> tuple[RunHub, MonitorServer]:
    """Serve the page of this run; print ``monitor: URL`` (with the token) on standard error.

    Parameters
    ----------
    checked : flowears.check.CheckedGraph
    graph : str
        The graph file as given.
    sets : dict
        The run's ``--set`` and overlay values (kept in the overlays the page saves).
    host, port : str, int
        Where to listen.

    Raises
    ------
    OSError
        The address cannot be used.
    """
    hub = RunHub(checked, graph, input_name=input_of(checked))   # the caller sets hub.on_tuned (run.json)
    server = MonitorServer(hub, host, port, sets=sets)
    url = server.start()
    print(f"monitor: {url}", file=sys.stderr, flush=True)
    return hub, server


def stop_monitor(hub: RunHub, server: MonitorServer, status: str) -> dict:
    """Tell the pages how the run ended, give them a moment to hear it, and stop serving.

    Returns
    -------
    dict
        What the monitor cost (``run.json``'s ``monitor``): CPU seconds of the server's thread and of the
        run's thread in the hub, and the updates sent.
    """
    hub.run_ended(status)
    if hub.clients:
        time.sleep(LINGER)
    server.stop()
    return {**server.stats(), "hub_cpu_seconds": round(hub.cpu_seconds, 4)}
