"""``run.json``: what a run was and how it ended, written when it starts and again when it ends.

The file is strict JSON (no ``NaN`` or ``Infinity``: a value that is not finite is ``null``) and is
replaced atomically, so a reader never sees half of it.  ``status`` is ``"running"`` from the start (a
folder whose run was killed still says what ran there), then ``"complete"``, ``"interrupted"`` (with the
signal) or ``"failed"`` (with the error).  A parameter changed while the graph ran (the monitor's live
tuning) is appended to ``tuning`` with the frame it took effect at, and the file rewritten then.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import signal
from pathlib import Path
from typing import Any

from flowears.outputs import RUN_FILE


def strict_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` and unknown objects by their ``str``."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict_json(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return strict_json(value.item())
    return str(value)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as strict, indented JSON to ``path`` through a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(strict_json(data), indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def input_of(checked: Any) -> str:
    """The input file of the run (resolved, e.g. the demo's cached recording), else the input argument."""
    for b in checked.sources:
        try:
            path = getattr(checked.blocks[b], "input_file", None)
        except Exception:  # a source that cannot say: fall back on the argument
            path = None
        if path:
            return str(Path(path).resolve())
    return str(checked.graph.arg_values.get("input", ""))


def _source_warnings(block: Any) -> list[str]:
    """What a source found wrong with its input without stopping (e.g. a truncated data chunk)."""
    try:
        return list(getattr(block, "input_warnings", None) or [])
    except Exception:  # a source that cannot tell: its own error comes when it starts
        return []


class RunRecord:
    """The ``run.json`` of one run in ``run_dir``.

    Parameters
    ----------
    run_dir : path
        The run folder.
    graph : str
        The graph file as given.
    args, sets : dict
        Graph arguments and parameter overrides of the command line.
    checked : flowears.check.CheckedGraph
    """

    def __init__(self, run_dir: str | Path, graph: str, args: dict, sets: dict, checked: Any) -> None:
        self.path = Path(run_dir) / RUN_FILE
        src = checked.out_specs[checked.sources[0]]
        meta = next(iter(src.values())).meta
        stft = [s.meta for specs in checked.out_specs.values() for s in specs.values() if s.meta.frame_length]
        self.checked = checked
        self.info: dict[str, Any] = {
            "status": "running", "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "graph": str(graph), "args": {k: str(v) for k, v in args.items()},
            "sets": {k: str(v) for k, v in sets.items()}, "input": input_of(checked),
            "sample_rate": meta.sample_rate, "hop": meta.hop,
            "frame_length": stft[0].frame_length if stft else None,
        }
        if meta.array is not None:  # for the monitor's sphere when it replays the run
            self.info["array"] = {"name": meta.array.name, "positions": meta.array.positions.tolist()}
        warnings = [w for b in checked.sources for w in _source_warnings(checked.blocks[b])]
        if warnings:
            self.info["warnings"] = warnings

    def started(self) -> None:
        """Write the record of a run that has begun."""
        write_json_atomic(self.path, self.info)

    def tuned(self, entry: dict[str, Any]) -> None:
        """Record a parameter changed while running (``{frame, t, block, param, value, previous}``): the
        ``tuning`` list grows and the file is rewritten at once, so a killed run keeps it too."""
        self.info.setdefault("tuning", []).append(dict(entry))
        write_json_atomic(self.path, self.info)

    def failed(self, error: str) -> None:
        """Record a run that a block or the framework ended with ``error``."""
        self.info.update(status="failed", error=error)
        write_json_atomic(self.path, self.info)

    def finished(self, result: Any) -> None:
        """Record a run that ended, completely or on a signal (``result``: a RunResult)."""
        info = self.info
        info["status"] = "interrupted" if result.interrupted else "complete"
        info.update(duration=result.audio_seconds, wall_seconds=result.wall_seconds,
                    real_time_factor=result.real_time_factor, interrupted=result.interrupted)
        if result.interrupted and result.stop_signal is not None:
            info["signal"] = signal.Signals(result.stop_signal).name
        repaired = {b: int(getattr(self.checked.blocks[b], "repaired_samples", 0) or 0) for b in self.checked.sources}
        if any(repaired.values()):
            info["repaired_samples"] = repaired
        info["live"] = result.live
        write_json_atomic(self.path, info)
