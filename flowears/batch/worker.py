"""One run of a batch, as a worker process does it: the run folder, its score, and its row of results.csv."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from flowears.batch.plan import Job


def _one_line(text: str) -> str:
    return " | ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):  # not inside a Dask worker (the benchmark's sequential runs)
        return f"pid {os.getpid()}"


def seeds_of(checked: Any) -> dict[str, Any]:
    """The seeds a run used: the graph's, and every block parameter ``seed`` that is set."""
    seeds: dict[str, Any] = {"graph": checked.graph.seed}
    for block_id, block in checked.blocks.items():
        value = block.param_values().get("seed") if "seed" in block.params else None
        if value is not None:
            seeds[f"{block_id}.seed"] = value
    return seeds


def score(job: Job) -> dict[str, Any]:
    """Evaluate a complete run against its truth, write ``RUN/eval.json`` as ``flowears eval`` does; the summary."""
    from flowears.evaluate.cli import _strict
    from flowears.evaluate.core import evaluate

    metrics = evaluate(job.run_dir, job.truth, **job.eval_options)
    (Path(job.run_dir) / "eval.json").write_text(json.dumps(_strict(metrics), indent=2) + "\n")
    return metrics["summary"]


def run_one(job: Job) -> dict[str, Any]:
    """Run ``job`` into its run folder (replacing an earlier run there) and score it; never raises for the run.

    The run has ``processes=1`` (a worker is one process per core already) and its outputs must stay in
    its folder.  Wall and CPU seconds are those of the run in this process; scoring is ``eval_s``.

    Returns
    -------
    dict
        The row of results.csv (docs/batch.md lists the columns); ``metrics`` holds the eval summary.
    """
    from flowears.cli import execute_run
    from flowears.diagnostics import GraphError
    from flowears.outputs import OutputError

    row: dict[str, Any] = {"run": job.name, "input": job.input, "labels": " ".join(job.labels),
                           "point": dict(job.point), "status": "failed",
                           "error": "", "worker": _worker_name(), "run_dir": job.run_dir,
                           "command": job.command(), "metrics": {}}
    seeds: dict[str, Any] = {}
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        outcome = execute_run(job.graph, job.args, job.sets, Path(job.run_dir), overwrite=True, batch=job.batch,
                              processes=1, seconds=job.seconds, progress=False, contained=True)
        row["status"], row["error"] = outcome.status, _one_line(outcome.error or "")
        seeds = seeds_of(outcome.checked)
        if outcome.result is not None:
            row["audio_s"] = outcome.result.audio_seconds
    except GraphError as exc:
        row["error"] = _one_line(exc.format())
    except (OutputError, OSError, ValueError) as exc:
        row["error"] = _one_line(str(exc))
    except Exception as exc:  # a block's bug: the row says what, the batch goes on
        row["error"] = _one_line(f"{type(exc).__name__}: {exc}")
    row["wall_s"], row["cpu_s"] = time.perf_counter() - wall, time.process_time() - cpu
    if job.scene_seed is not None:
        seeds["scene"] = job.scene_seed
    row["seeds"] = seeds
    if row["status"] == "complete" and job.truth:
        t0 = time.perf_counter()
        try:
            row["metrics"] = score(job)
        except Exception as exc:  # the run is there; its score is not
            row["status"], row["error"] = "failed", _one_line(f"scoring: {type(exc).__name__}: {exc}")
        row["eval_s"] = time.perf_counter() - t0
    return row
