"""The batch on Dask distributed: which runs are left, the cluster, the progress bar, the files of ``OUT/``.

A run is a Dask task (:func:`flowears.batch.worker.run_one`) on a worker process with one thread, so one run
per core at a time.  A task whose worker dies is given to another worker by the scheduler (``retries`` of
them; ``distributed.scheduler.allowed-failures``); a run that fails is a row with its error.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import logging
import math
import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from flowears.batch.inputs import collect_inputs
from flowears.batch.plan import Job, plan_jobs
from flowears.batch.results import flat_row, plot_metrics, read_csv, summary_markdown, write_csv
from flowears.batch.worker import run_one
from flowears.outputs import RUN_FILE
from flowears.runinfo import strict_json, write_json_atomic
from flowears.yamlpos import parse_scalar

BATCH_FILE = "batch.json"
#: What must be the same for an earlier batch's runs in OUT to be kept (inputs and sweep points may grow).
CONFIG_KEYS = ("graph", "graph_sha256", "args", "sets", "eval", "seconds", "batch")


class BatchError(ValueError):
    """A batch that cannot start (its folder, its inputs, its options); nothing was run."""


@dataclass
class BatchSettings:
    """Everything ``flowears batch`` was asked (see :func:`run_batch`)."""

    graph: Path
    inputs: list[str]
    out: Path
    sweep: dict[str, list[Any]] = field(default_factory=dict)
    args: dict[str, Any] = field(default_factory=dict)
    sets: dict[str, Any] = field(default_factory=dict)
    workers: int | None = None
    scheduler: str | None = None
    retries: int = 2
    eval_options: dict[str, Any] = field(default_factory=dict)
    seconds: float | None = None
    batch: int = 64
    overwrite: bool = False
    quiet: bool = False


@dataclass
class BatchReport:
    """What a batch did: run counts, and the rows of results.csv in the jobs' order."""

    rows: list[dict[str, str]]
    kept: int
    ran: int
    interrupted: bool = False

    def count(self, status: str) -> int:
        return sum(r.get("status") == status for r in self.rows)


class RunBar:
    """A one-line bar over the runs of a batch, drawn only on a terminal."""

    def __init__(self, stream: IO[str], total: int, enabled: bool) -> None:
        self.stream, self.total, self.enabled = stream, total, enabled and total > 0
        self.done = self.failed = 0
        self.t0 = time.monotonic()

    def update(self, status: str) -> None:
        self.done += 1
        self.failed += status != "complete"
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.t0
        left = elapsed / self.done * (self.total - self.done)
        share = self.done / self.total
        bar = "#" * int(30 * share) + "." * (30 - int(30 * share))
        failed = f"  {self.failed} failed" if self.failed else ""
        self.stream.write(f"\r[{bar}] {self.done}/{self.total} runs{failed}  {elapsed:.0f} s, ~{left:.0f} s left ")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            self.stream.write("\n")
            self.stream.flush()


def _config(s: BatchSettings) -> dict[str, Any]:
    return strict_json({"graph": str(s.graph), "graph_sha256": hashlib.sha256(s.graph.read_bytes()).hexdigest(),
                        "args": {k: str(v) for k, v in s.args.items()},
                        "sets": {k: str(v) for k, v in s.sets.items()},
                        "eval": s.eval_options, "seconds": s.seconds, "batch": s.batch})


def _earlier_batch(s: BatchSettings, config: dict[str, Any]) -> dict[str, Any] | None:
    """The batch.json of an earlier batch in OUT whose runs may be kept; None when OUT is new or empty."""
    out = s.out
    if out.exists() and not out.is_dir():
        raise BatchError(f"the batch folder {out} is a file; give a folder with -o")
    if not out.is_dir() or not any(out.iterdir()):
        return None
    try:
        earlier = json.loads((out / BATCH_FILE).read_text())
    except FileNotFoundError:
        raise BatchError(f"the batch folder {out} is not empty and holds no flowears batch ({BATCH_FILE}); give "
                         f"a new or empty folder with -o") from None
    except (OSError, ValueError) as exc:
        raise BatchError(f"{out / BATCH_FILE}: cannot read it ({exc}); give a new folder with -o") from None
    differ = [k for k in CONFIG_KEYS if earlier.get("config", {}).get(k) != config.get(k)]
    if differ and not s.overwrite:
        raise BatchError(f"the batch folder {out} holds a batch with other settings ({', '.join(differ)} "
                         f"differ); give a new folder with -o, or add --overwrite to redo its runs")
    return None if differ else earlier


def _complete(job: Job, row: dict[str, str] | None) -> bool:
    """A run an earlier batch finished with these parameters: kept, not redone."""
    if not row or row.get("status") != "complete":
        return False
    try:
        info = json.loads((Path(job.run_dir) / RUN_FILE).read_text())
    except (OSError, ValueError):
        return False
    return (info.get("status") == "complete" and info.get("graph") == job.graph
            and info.get("args") == {k: str(v) for k, v in job.args.items()}
            and info.get("sets") == {k: str(v) for k, v in job.sets.items()}
            and (not job.truth or (Path(job.run_dir) / "eval.json").is_file()))


def _lost_row(job: Job, why: str, status: str = "failed") -> dict[str, Any]:
    return {"run": job.name, "input": job.input, "labels": " ".join(job.labels), "point": dict(job.point),
            "status": status, "error": why,
            "run_dir": job.run_dir, "command": job.command(), "metrics": {}}


def _seeds(cell: str) -> dict[str, Any]:
    return {k: parse_scalar(v) for k, _, v in (item.partition("=") for item in cell.split())}


def _client(s: BatchSettings) -> tuple[Any, Any]:
    """A Dask client on ``--scheduler``, or on a new LocalCluster of one-thread worker processes."""
    import dask
    from distributed import Client, LocalCluster

    if s.scheduler:
        try:
            return Client(s.scheduler, timeout="20s"), None
        except OSError as exc:
            raise BatchError(f"--scheduler {s.scheduler}: cannot reach it ({exc})") from None
    # Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers: numpy's large temporaries then go back to
    # the system and come back at every block call (runs measured 50 % slower); keep its one-thread settings.
    env = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
           if k != "MALLOC_TRIM_THRESHOLD_"}
    try:
        with dask.config.set({"distributed.scheduler.allowed-failures": s.retries,
                              "distributed.nanny.pre-spawn-environ": env}):
            cluster = LocalCluster(n_workers=s.workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None, silence_logs=logging.ERROR)
    except Exception as exc:  # a worker process that cannot start says why in its own log
        raise BatchError(f"cannot start a local Dask cluster ({type(exc).__name__}: {exc})") from None
    return Client(cluster), cluster


def run_batch(s: BatchSettings, stream: IO[str] = sys.stderr) -> BatchReport:
    """Run a batch into ``s.out``: the runs not complete there already, then results.csv, summary.md, plot.

    Raises
    ------
    BatchError
        Before anything ran: the folder holds something else, an input is missing, the graph takes no
        ``input``.
    KeyboardInterrupt
        After the files of OUT are written for the runs that ended (the runs in flight are rows
        "interrupted").
    """
    from flowears.batch.inputs import InputError
    from flowears.evaluate.regression import _declared_args

    if not s.graph.is_file():
        raise BatchError(f"{s.graph}: no such graph file")
    declared = _declared_args(s.graph)
    if "input" not in declared:
        raise BatchError(f"{s.graph}: the graph declares no 'input' argument (args: input: ...), so a batch "
                         f"cannot give it its inputs")
    clash = sorted(set(s.sweep) & (set(s.args) | set(s.sets) | {"input"}))
    if clash:
        raise BatchError(f"--sweep {clash[0]}: also set by -a/--set (or it is the input); sweep it or set it")
    try:
        inputs = collect_inputs(s.inputs)
    except InputError as exc:
        raise BatchError(str(exc)) from None
    config = _config(s)
    earlier = _earlier_batch(s, config)
    jobs = plan_jobs(s.graph, inputs, s.sweep, s.args, s.sets, s.out, declared, eval_options=s.eval_options,
                     seconds=s.seconds, batch=s.batch)
    old = read_csv(s.out / "results.csv") if earlier is not None else {}
    rows = {j.name: old[j.name] for j in jobs if _complete(j, old.get(j.name))}
    todo = [j for j in jobs if j.name not in rows]
    sweep_keys = list(s.sweep)
    info: dict[str, Any] = {
        "flowears_batch": 1, "config": config, "status": "running",
        "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "inputs": [i.given for i in inputs], "sweep": s.sweep,
        "engine": {"scheduler": s.scheduler or "LocalCluster",
                   "workers": None if s.scheduler else s.workers or os.cpu_count(),
                   "retries": s.retries},
    }
    s.out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(s.out / BATCH_FILE, info)

    def save(final: bool = False) -> list[dict[str, str]]:
        ordered = [rows[j.name] for j in jobs if j.name in rows]
        write_csv(s.out / "results.csv", ordered, sweep_keys)
        if final:
            (s.out / "summary.md").write_text(summary_markdown(ordered, sweep_keys, f"flowears batch: {s.graph}"))
            plot_metrics(ordered, s.sweep, s.out / "metrics.png")
            info["runs"] = {r["run"]: {"input": r.get("input"), "status": r.get("status"),
                                       "seeds": _seeds(r.get("seeds", "")), "command": r.get("command")}
                            for r in ordered}
            info["finished"] = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
            write_json_atomic(s.out / BATCH_FILE, info)
        return ordered

    if not s.quiet:
        print(f"flowears batch: {len(jobs)} runs ({len(inputs)} inputs x {len(jobs) // max(len(inputs), 1)} sweep "
              f"points); {len(rows)} complete already, {len(todo)} to run; results in {s.out}/", file=stream)
    bar = RunBar(stream, len(todo), enabled=not s.quiet and stream.isatty())
    started = time.time()
    interrupted = None
    if todo:
        try:
            _run_on_dask(s, todo, rows, bar, save)
        except KeyboardInterrupt as exc:
            interrupted = exc
            for job in todo:  # in flight when the batch stopped: the workers went with the cluster
                if job.name not in rows and _started_since(job, started):
                    rows[job.name] = flat_row(_lost_row(job, "the batch was interrupted before this run ended",
                                                        "interrupted"))
    bar.close()
    info["engine"]["versions"] = _versions()
    info["status"] = "interrupted" if interrupted else "complete"
    ordered = save(final=True)
    report = BatchReport(ordered, kept=len(jobs) - len(todo), ran=len(todo), interrupted=interrupted is not None)
    if not s.quiet:
        print(f"flowears batch: {report.count('complete')} complete ({report.kept} kept from an earlier batch), "
              f"{report.count('failed')} failed, {report.count('interrupted')} interrupted; "
              f"{s.out / 'results.csv'}, {s.out / 'summary.md'}", file=stream)
    if interrupted is not None:
        raise interrupted
    return report


def _started_since(job: Job, t0: float) -> bool:
    path = Path(job.run_dir) / RUN_FILE
    try:
        return path.stat().st_mtime >= math.floor(t0) and json.loads(path.read_text()).get("status") == "running"
    except (OSError, ValueError):
        return False


def _versions() -> dict[str, str]:
    from importlib import metadata

    return {p: metadata.version(p) for p in ("flowears", "dask", "distributed")}


def _run_on_dask(s: BatchSettings, todo: list[Job], rows: dict[str, dict[str, str]], bar: RunBar, save) -> None:
    """Submit ``todo``, put each row in ``rows`` as it comes (results.csv rewritten), until all are back."""
    from distributed import as_completed

    from flowears.batch.plugin import WarmUp

    client, cluster = _client(s)
    tag = uuid.uuid4().hex[:8]
    try:
        client.register_plugin(WarmUp())
        futures = {client.submit(run_one, job, key=f"flowears-run-{job.name}-{tag}", pure=False,
                                 retries=s.retries): job for job in todo}
        try:
            for future in as_completed(futures):
                job = futures[future]
                try:
                    row = future.result()
                except Exception as exc:  # KilledWorker: the run took down every worker it was given
                    row = _lost_row(job, f"{type(exc).__name__}: {exc}")
                rows[job.name] = flat_row(row)
                bar.update(row["status"])
                save()
        except BaseException:
            client.cancel(list(futures))
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
