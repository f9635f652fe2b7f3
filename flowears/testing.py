"""Helpers for tests: run one block on arrays, run a graph on a file, compare taps with goldens.

Regenerate golden files on purpose with ``FLOWEARS_UPDATE_GOLDENS=1 pytest ...``
(or ``pytest --update-goldens`` when the project's conftest adds that flag).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from flowears.block import Block, Clock, RunContext, Source, StreamMeta


def run_block(block: Block, inputs: dict[str, np.ndarray] | None = None, meta: StreamMeta | None = None,
              batch: int | None = None, seed: int = 0, output_dir: str | Path = ".",
              frames: int | None = None, block_id: str | None = None) -> dict[str, np.ndarray]:
    """Run one block on arrays, without a graph.

    Parameters
    ----------
    block : Block
        A constructed block (``SrpPhat(array="cube8")``).
    inputs : dict of str to numpy.ndarray
        Each input's frames, leading axis T.
    meta : StreamMeta
        Metadata of the inputs (sample rate, hop, frame length, array...).
    batch : int, optional
        Frames per ``process`` call (default: all at once).
    frames : int, optional
        For sources: how many frames to read at most (default: until the end).
    block_id : str, optional
        The id the block runs under; with ``seed`` it seeds ``ctx.rng()``.  Default: the class name,
        so a random block gives the same output whether or not the block library was loaded.

    Returns
    -------
    dict of str to numpy.ndarray
        Every output, the batches concatenated along the time axis.
    """
    from flowears.check import resolve_sizes

    inputs = inputs or {}
    meta = meta or StreamMeta()
    out_meta = block.derive(meta)
    sizes = resolve_sizes(block, inputs, out_meta)
    ctx = RunContext(block_id or type(block).__name__, {k: meta for k in inputs}, {k: out_meta for k in block.outputs},
                     sizes, seed, Path(output_dir), Clock())
    block.ctx = ctx
    block.start(ctx)
    collected: dict[str, list[np.ndarray]] = {name: [] for name in block.outputs}
    try:
        if isinstance(block, Source):
            step = batch or 64
            total = 0
            while frames is None or total < frames:
                got = block.read(step if frames is None else min(step, frames - total))
                if got is None:
                    break
                for name, arr in got.items():
                    collected[name].append(arr)
                total += next(iter(got.values())).shape[0] if got else 0
        else:
            t_total = next(iter(inputs.values())).shape[0] if inputs else 0
            step = batch or max(t_total, 1)
            for t0 in range(0, max(t_total, 1), step):
                chunk = {k: v[t0:t0 + step] for k, v in inputs.items()}
                got = block.process(**chunk)
                for name, arr in (got or {}).items():
                    collected[name].append(arr)
    finally:
        block.stop()
    return {name: np.concatenate(parts, axis=0) if parts else np.zeros((0,)) for name, parts in collected.items()}


def run_graph(graph: str | Path, args: dict[str, Any] | None = None, sets: dict[str, Any] | None = None,
              taps: list[str] | tuple[str, ...] = (), **options: Any):
    """Load, check and run a graph file; return the :class:`flowears.scheduler.RunResult` with its taps."""
    from flowears.api import run

    return run(graph, args=args, sets=sets, taps=list(taps), **options)


def swap_type(text: str, block: str, new_type: str, extra: str | None = None) -> str:
    """A graph file's text with the ``type:`` of ``block`` replaced, and nothing else changed.

    The block must be written on its own line as ``  ID: {type: OLD, ...}`` (the style of the shipped
    graphs); ``extra`` (e.g. ``"method: gevd"``) is added right after the type.  This is the one-line edit
    a user makes to swap a method, as graph-level tests and benchmarks do it.

    Raises
    ------
    ValueError
        If the block is not on exactly one such line.
    """
    line = re.compile(rf"^(  {re.escape(block)}:\s*\{{type: )[\w.]+([,}}])", re.M)
    if len(line.findall(text)) != 1:
        raise ValueError(f"block {block!r} is not on one line written '  {block}: {{type: ...}}'")
    return line.sub(lambda m: m.group(1) + new_type + (f", {extra}" if extra else "") + m.group(2), text)


def updating_goldens() -> bool:
    return os.environ.get("FLOWEARS_UPDATE_GOLDENS", "") not in ("", "0")


def assert_matches_golden(taps: dict[str, np.ndarray], golden: str | Path, rtol: float = 1e-5,
                          atol: float = 1e-6, tolerances: dict[str, tuple[float, float]] | None = None) -> None:
    """Compare taps with a golden ``.npz`` (write it instead when regenerating goldens).

    Parameters
    ----------
    taps : dict of str to numpy.ndarray
        Tap name (``"block.port"``) to array.
    golden : path
        The ``.npz`` file.
    rtol, atol : float
        Default tolerances; ``tolerances`` sets them per tap name.
    """
    golden = Path(golden)
    if updating_goldens() or not golden.exists():
        if not updating_goldens():
            raise AssertionError(f"golden file {golden} does not exist; run with FLOWEARS_UPDATE_GOLDENS=1 "
                                 "to create it, then review and commit it")
        golden.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(golden, **taps)
        return
    with np.load(golden) as ref:
        missing = sorted(set(ref.files) - set(taps))
        extra = sorted(set(taps) - set(ref.files))
        if missing or extra:
            raise AssertionError(f"{golden}: taps differ: missing {missing}, not in golden {extra}")
        for name in ref.files:
            r_tol, a_tol = (tolerances or {}).get(name, (rtol, atol))
            want, got = ref[name], taps[name]
            if want.shape != got.shape:
                raise AssertionError(f"{golden}: tap {name}: shape {got.shape}, golden {want.shape}")
            np.testing.assert_allclose(got, want, rtol=r_tol, atol=a_tol, err_msg=f"tap {name} vs {golden}")
