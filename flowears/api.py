"""Everything the command line does, one call away from Python.

>>> from flowears import api
>>> result = api.run("graphs/passthrough.yaml", args={"input": "in.wav"}, taps=["stft.spectra"])
>>> result.taps["stft.spectra"].shape     # (T, M, K)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from flowears.check import CheckedGraph, check_graph
from flowears.diagnostics import Collector, Diagnostic, GraphError
from flowears.graph import load_graph
from flowears.scheduler import RunOptions, RunResult, Scheduler


def load(graph: str | Path, args: dict[str, Any] | None = None,
         sets: dict[str, Any] | None = None, set_pos: dict[str, Any] | None = None) -> CheckedGraph:
    """Load, expand and check a graph file (``set_pos``: where some ``sets`` were written, an overlay file).

    Raises
    ------
    flowears.diagnostics.GraphError
        With every problem found, each with its file position.
    """
    errors = Collector()
    try:
        g = load_graph(graph, args, sets, errors, set_pos)
    except GraphError:
        raise
    checked = check_graph(g, errors)
    errors.raise_if_any()
    return checked


def check(graph: str | Path, args: dict[str, Any] | None = None,
          sets: dict[str, Any] | None = None) -> list[Diagnostic]:
    """Every problem of a graph file (an empty list when it is fine)."""
    try:
        load(graph, args, sets)
    except GraphError as exc:
        return exc.diagnostics
    return []


def run(graph: str | Path | CheckedGraph, args: dict[str, Any] | None = None,
        sets: dict[str, Any] | None = None, taps: list[str] | tuple[str, ...] = (), batch: int = 64,
        output_dir: str | Path = ".", progress: bool | None = False, tap_file: str | Path | None = None,
        max_frames: int | None = None, stream: Any = None, processes: int | None = None, pace: bool = False,
        observer: Any = None) -> RunResult:
    """Load, check and run a graph; return its :class:`~flowears.scheduler.RunResult` with the taps.

    Parameters
    ----------
    graph : path or CheckedGraph
        A graph file, or a graph already loaded with :func:`load`.
    args, sets : dict, optional
        Graph arguments and ``block.param`` overrides.
    taps : list of str
        Ports to record (``"loc.potentials"``); returned in ``result.taps``.
    batch : int
        Frames per block call for file inputs (results do not depend on it).
    output_dir : path
        Folder for relative output paths.
    tap_file : path, optional
        Also save the taps to this ``.npz``.
    max_frames : int, optional
        Stop after this many frames.
    processes : int, optional
        Pipeline stages for file inputs, one process each (results do not depend on it); default one
        per core, at most 4.  Live runs use one unless it is given.
    pace : bool
        Read a file input no faster than real time.
    observer : flowears.scheduler.RunObserver, optional
        Told of every batch and asked for parameter changes between batches (the monitor); the run
        then stays in one process.
    """
    checked = graph if isinstance(graph, CheckedGraph) else load(graph, args, sets)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    options = RunOptions(batch=batch, taps=list(taps), output_dir=out, progress=progress, stream=stream,
                         max_frames=max_frames, processes=processes, pace=pace, observer=observer)
    result = Scheduler(checked, options).run()
    if tap_file is not None:
        save_taps(result.taps, tap_file)
    return result


def save_taps(taps: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write taps to a ``.npz`` (keys ``block.port``), atomically so a crash leaves no half file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **taps)
    tmp.replace(path)
    return path
