"""Run folders and output paths: what a run will write, checked before anything is written.

The semantics a careful user can rely on (docs/graph-format.md, "Outputs"):

- A run writes into one **run folder** (``-o``); relative output paths of the graph go there.  Its
  ``run.json`` is written first (``"status": "running"``) and rewritten at the end, so a folder with a
  ``run.json`` is a flowears run, even one that was killed.
- A run folder that holds an earlier run is refused unless ``--overwrite``, which empties it first, so a
  folder never mixes two runs.  A non-empty folder that is not a run folder is always refused: flowears
  deletes only what it wrote.
- An output outside the run folder (an absolute sink path) that already exists is refused unless
  ``--overwrite``.
- An output that is, or would overwrite, one of the run's inputs (the audio read, an array file, the graph
  file itself) is always refused, and so is a run folder that holds an input (``--overwrite`` would
  delete it).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flowears.diagnostics import Collector, Pos

RUN_FILE = "run.json"


class OutputError(ValueError):
    """An output that would lose data or cannot be written; the message says what to do instead."""


@dataclass(frozen=True)
class PlannedOutput:
    """A path a block of the graph will write.

    Attributes
    ----------
    block, param : str
        The block id and the parameter that names the path.
    path : pathlib.Path
        Absolute path (relative values resolved against the run folder).
    kind : {"file", "dir"}
        A file, or a folder the block fills with files.
    pos : Pos or None
        Where the parameter is set in the graph file.
    """

    block: str
    param: str
    path: Path
    kind: str
    pos: Pos | None

    def describe(self) -> str:
        return f"{self.block}.{self.param} ({self.path})"


def planned_outputs(checked: Any, output_dir: str | Path) -> list[PlannedOutput]:
    """Every output path the blocks of ``checked`` declare (``Param(output=...)``), resolved.

    Parameters
    ----------
    checked : flowears.check.CheckedGraph
    output_dir : path
        The run folder, where relative output paths go.
    """
    out_dir = Path(output_dir)
    found = []
    for block_id, block in checked.blocks.items():
        node = checked.graph.nodes.get(block_id)
        for name, decl in block.params.items():
            value = block.param_values().get(name) if decl.output else None
            if not isinstance(value, str) or not value:
                continue
            path = Path(value).expanduser()
            path = path if path.is_absolute() else out_dir / path
            pos = node.param_pos.get(name, node.pos) if node is not None else None
            found.append(PlannedOutput(block_id, name, Path(os.path.abspath(path)), decl.output, pos))
    return found


def run_inputs(checked: Any) -> list[tuple[str, Path]]:
    """The files a run reads: ``(what, absolute path)`` for the graph file, audio inputs and array files."""
    inputs: list[tuple[str, Path]] = [("the graph file", Path(checked.graph.file).resolve())]
    for block_id, block in checked.blocks.items():
        try:
            audio = getattr(block, "input_file", None)
        except Exception:  # a source that cannot name its file yet: its own error comes when it starts
            audio = None
        if audio:
            inputs.append((f"the input of {block_id!r}", Path(audio).resolve()))
        for name, value in block.param_values().items():
            array_file = getattr(value, "path", None) if type(value).__name__ == "MicArray" else None
            if array_file is not None:
                inputs.append((f"the array file of {block_id}.{name}", Path(array_file).resolve()))
    return inputs


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
    except ValueError:
        return False
    return True


def _existing_ancestor(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists():
            return parent
    return Path("/")


def writability_problems(output: PlannedOutput, run_dir: Path) -> str | None:
    """Why ``output`` cannot be written, or None (checked without creating anything)."""
    path = output.path
    if output.kind == "file" and path == Path(os.path.abspath(run_dir)):
        return f"{output.param} names the output folder itself ({run_dir}); give a file name"
    if output.kind == "file" and path.is_dir():
        return f"{path} is a folder; {output.param} names a file"
    if output.kind == "dir" and path.exists() and not path.is_dir():
        return f"{path} is a file; {output.param} names a folder"
    base = _existing_ancestor(path.parent if output.kind == "file" else path)
    if not base.is_dir():
        return f"cannot create {path}: {base} is a file, not a folder"
    if not os.access(base, os.W_OK | os.X_OK):
        return f"cannot write {path}: no permission to write in {base}"
    return None


def input_overlaps(outputs: Iterable[PlannedOutput],
                   inputs: list[tuple[str, Path]]) -> list[tuple[PlannedOutput, str]]:
    """Outputs that are, or (folders) would hold, one of the run's inputs, with the reason."""
    problems: list[tuple[PlannedOutput, str]] = []
    for output in outputs:
        for what, path in inputs:
            hit = path == output.path if output.kind == "file" else _inside(path, output.path)
            if hit:
                verb = "is" if output.kind == "file" else "holds"
                problems.append((output, f"{output.describe()} {verb} {what}; writing it would destroy the "
                                         f"file being read — write the output elsewhere"))
    return problems


def check_outputs(checked: Any, output_dir: str | Path, errors: Collector) -> None:
    """Report (``flowears check``) outputs that cannot be written or would overwrite an input."""
    outputs = planned_outputs(checked, output_dir)
    for output in outputs:
        why = writability_problems(output, Path(output_dir))
        if why:
            errors.error(f"block {output.block!r}: {why}", output.pos,
                         "give a path in a folder you can write, or another output folder with -o")
    for output, why in input_overlaps(outputs, run_inputs(checked)):
        errors.error(why, output.pos)


def _listing(folder: Path, limit: int = 4) -> str:
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir())
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def prepare_run_folder(run_dir: str | Path, outputs: list[PlannedOutput], inputs: list[tuple[str, Path]],
                       overwrite: bool = False) -> None:
    """Make ``run_dir`` ready for a new run, or raise :class:`OutputError` before anything is touched.

    See the module docstring for the rules.  With ``overwrite``, an earlier run folder is emptied (its
    files and folders removed) and existing outputs outside it will be replaced.
    """
    run_dir = Path(run_dir)
    overlaps = input_overlaps(outputs, inputs)
    problems = [why for _, why in overlaps]
    if run_dir.exists() and not run_dir.is_dir():
        problems.append(f"the output folder {run_dir} is a file; give a folder with -o")
    elif run_dir.is_dir() and any(run_dir.iterdir()):
        if not (run_dir / RUN_FILE).is_file():
            problems.append(f"the output folder {run_dir} is not empty and holds no flowears run "
                            f"({_listing(run_dir)}); give a new or empty folder with -o")
        elif not overwrite:
            problems.append(f"the output folder {run_dir} holds an earlier run ({_listing(run_dir)}); give a "
                            f"new folder with -o, or add --overwrite to replace that run")
        else:
            # --overwrite empties the folder: never when that would delete something this run reads
            problems.extend(f"the output folder {run_dir} holds {what} ({path}), and --overwrite empties it; "
                            f"keep inputs outside run folders, or choose another -o"
                            for what, path in inputs if _inside(path, run_dir.resolve()))
    overlapping = {id(o) for o, _ in overlaps}
    outside = [o for o in outputs if not _inside(o.path, run_dir.resolve()) and o.path.exists()
               and id(o) not in overlapping]
    if outside and not overwrite:
        problems.extend(f"{o.describe()} exists already; add --overwrite to replace it, or write elsewhere"
                        for o in outside)
    for output in outputs:
        why = writability_problems(output, run_dir)
        if why:
            problems.append(f"block {output.block!r}: {why}")
    if problems:
        raise OutputError("\n".join(problems))
    if run_dir.is_dir() and overwrite and (run_dir / RUN_FILE).is_file():
        for child in run_dir.iterdir():
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    run_dir.mkdir(parents=True, exist_ok=True)
