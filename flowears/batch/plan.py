"""The runs of a batch: the grid of sweep points times the inputs, each with its run folder and command line."""

from __future__ import annotations

import itertools
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flowears.batch.inputs import BatchInput
from flowears.yamlpos import parse_scalar


class SweepError(ValueError):
    """A ``--sweep`` that cannot be read; the message says how to write it."""


def parse_sweep(items: list[str] | None) -> dict[str, list[Any]]:
    """``["loc.count=2,4", "e_t=0.001,0.002"]`` -> ``{"loc.count": [2, 4], "e_t": [0.001, 0.002]}``.

    A name with a dot is a block parameter (``--set``), one without a graph argument (``-a``).  Values are
    read as on the command line (``4`` an int, ``1e-3`` a float).
    """
    sweep: dict[str, list[Any]] = {}
    for item in items or []:
        key, eq, values = item.partition("=")
        key = key.strip()
        texts = [v.strip() for v in values.split(",")]
        if not eq or not key or not all(texts):
            raise SweepError(f"--sweep {item!r}: write --sweep BLOCK.PARAM=V1,V2,... (or ARG=V1,V2 for a "
                             f"graph argument)")
        if key in sweep:
            raise SweepError(f"--sweep {key} is given twice; list all its values in one --sweep")
        sweep[key] = [parse_scalar(t) for t in texts]
    return sweep


def grid(sweep: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """Every combination of the sweep's values (one empty point without a sweep)."""
    keys = list(sweep)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(sweep[k] for k in keys))]


def point_label(point: dict[str, Any]) -> str:
    """A sweep point as a file-name-safe label: ``loc.count=2,track.seed=0``."""
    text = ",".join(f"{k}={v}" for k, v in point.items())
    return re.sub(r"[^A-Za-z0-9._=,+-]+", "_", text)


@dataclass(frozen=True)
class Job:
    """One run of a batch: what a worker needs, in plain picklable values.

    Attributes
    ----------
    name : str
        The run's folder name under ``OUT/runs/``.
    graph : str
        Absolute path of the graph file.
    args, sets : dict
        Every graph argument and ``block.param`` override of this run (sweep values included).
    run_dir : str
        Absolute path of the run folder.
    input : str
        The input as given on the command line.
    point : dict
        The sweep values of this run.
    truth : str or None
        The scene's ``truth.json``: the run is scored.
    eval_options : dict
        Keyword arguments of :func:`flowears.evaluate.evaluate`.
    seconds : float or None
        Stop after this many seconds of input.
    batch : int
        Frames per block call.
    scene_seed : int or None
        The seed of the simulated scene.
    labels : tuple of str
        The scene's class labels.
    """

    name: str
    graph: str
    args: dict[str, Any]
    sets: dict[str, Any]
    run_dir: str
    input: str
    point: dict[str, Any] = field(default_factory=dict)
    truth: str | None = None
    eval_options: dict[str, Any] = field(default_factory=dict)
    seconds: float | None = None
    batch: int = 64
    scene_seed: int | None = None
    labels: tuple[str, ...] = ()

    def command(self) -> str:
        """The ``flowears run`` command line that redoes this run in its folder (and scores it)."""
        words = ["flowears", "run", self.graph]
        for k, v in self.args.items():
            words += ["-a", f"{k}={v}"]
        for k, v in self.sets.items():
            words += ["--set", f"{k}={v}"]
        if self.seconds is not None:
            words += ["--seconds", f"{self.seconds:g}"]
        if self.batch != 64:
            words += ["--batch", str(self.batch)]
        words += ["--processes", "1", "-o", self.run_dir, "--overwrite", "-q"]
        line = shlex.join(words)
        if self.truth:
            words = ["flowears", "eval", self.run_dir, "--truth", self.truth, "-q"]
            if not self.eval_options.get("audio", True):
                words.append("--no-audio")
            if "excerpt_s" in self.eval_options:
                words += ["--excerpt", f"{self.eval_options['excerpt_s']:g}"]
            line += " && " + shlex.join(words)
        return line


def plan_jobs(graph: Path, inputs: list[BatchInput], sweep: dict[str, list[Any]], args: dict[str, Any],
              sets: dict[str, Any], out: Path, declared: set[str], **options: Any) -> list[Job]:
    """The runs of a batch, input-major (every sweep point of the first input, then the next input's).

    Parameters
    ----------
    graph : pathlib.Path
        The graph file (absolute).
    inputs : list of BatchInput
    sweep : dict
        From :func:`parse_sweep`.
    args, sets : dict
        ``-a`` and ``--set`` of the command line (the same for every run).
    out : pathlib.Path
        The batch folder (absolute); run folders go to ``out/runs/``.
    declared : set of str
        The graph's argument names: a scene's array goes to ``array`` when the graph has it and ``-a`` does
        not set it.
    **options
        ``eval_options``, ``seconds``, ``batch`` for every :class:`Job`.
    """
    jobs = []
    for inp in inputs:
        base: dict[str, Any] = {"input": str(inp.audio)}
        if inp.array and "array" in declared and "array" not in args:
            base["array"] = inp.array
        for point in grid(sweep):
            run_args = {**base, **args, **{k: v for k, v in point.items() if "." not in k}}
            run_sets = {**sets, **{k: v for k, v in point.items() if "." in k}}
            name = inp.name + (f"--{point_label(point)}" if point else "")
            jobs.append(Job(name, str(graph), run_args, run_sets, str(out / "runs" / name), inp.given, point,
                            str(inp.truth) if inp.truth else None, scene_seed=inp.scene_seed, labels=inp.labels,
                            **options))
    return jobs
