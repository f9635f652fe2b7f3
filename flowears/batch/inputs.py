"""What a batch runs on: audio files, scene folders (scored against their truth) and suite index files."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import yaml

from flowears.paths import find_data_file

#: Files read as a suite index (anything else that is a file is audio; ``truth.json`` names its scene).
INDEX_SUFFIXES = (".json", ".yaml", ".yml")


class InputError(ValueError):
    """An input of the batch that is missing or is not what it claims; the message names it."""


@dataclass(frozen=True)
class BatchInput:
    """One input of a batch.

    Attributes
    ----------
    name : str
        Short name, unique in the batch (the run folders start with it).
    given : str
        The input as given (audio file, scene folder), for results.csv.
    audio : pathlib.Path
        Absolute path of the audio the graph reads (``-a input=``).
    truth : pathlib.Path or None
        The scene's ``truth.json``: runs on it are scored.
    array : str or None
        The scene's microphone array file (absolute), for graphs that declare ``array``.
    scene_seed : int or None
        The seed the scene was simulated with.
    labels : tuple of str
        The scene's class labels (truth.json ``labels``), to group results by.
    """

    name: str
    given: str
    audio: Path
    truth: Path | None = None
    array: str | None = None
    scene_seed: int | None = None
    labels: tuple[str, ...] = ()


def read_suite_index(path: Path) -> list[tuple[Path, tuple[str, ...]]]:
    """The scene folders a suite index lists (resolved against the index's folder), with their class labels.

    The index is JSON or YAML: a list, or a mapping with a ``scenes`` list; each entry is a folder
    path or a mapping naming it under ``dir``, ``path`` or ``folder`` (``flowears simulate --suite`` writes
    ``DIR/suite.json``: a mapping whose scenes have ``folder`` and ``status``).  A scene whose ``status``
    is not ``ok`` (not simulated) is an error.  Labels come from an entry's ``classes`` or ``labels``.
    """
    try:
        data = (json.loads if path.suffix == ".json" else yaml.safe_load)(path.read_text())
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: cannot read the suite index ({exc})") from None
    entries = data.get("scenes") if isinstance(data, dict) else data
    if not isinstance(entries, list):
        raise InputError(f"{path}: a suite index is a list of scene folders, or a mapping with 'scenes:'")
    folders = []
    for i, entry in enumerate(entries):
        rel = entry if isinstance(entry, str) else next(
            (entry[k] for k in ("dir", "path", "folder") if isinstance(entry, dict) and k in entry), None)
        if not isinstance(rel, str):
            raise InputError(f"{path}: scene {i + 1} names no folder (give its path, or dir: PATH)")
        status = entry.get("status", "ok") if isinstance(entry, dict) else "ok"
        if status != "ok":  # not simulated: a batch never drops a scene of its suite unsaid
            why = entry.get("error") or "simulate the suite first"
            raise InputError(f"{path}: scene {entry.get('id', i + 1)} is not simulated (status {status}: {why})")
        labels = (entry.get("classes") or entry.get("labels") or []) if isinstance(entry, dict) else []
        folders.append(((path.parent / rel).resolve(), tuple(str(label) for label in labels)))
    return folders


def _scene(folder: Path, given: str, labels: tuple[str, ...] = ()) -> BatchInput:
    truth_path = folder / "truth.json"
    try:
        truth = json.loads(truth_path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{truth_path}: cannot read the scene's ground truth ({exc})") from None
    audio = folder / (truth.get("mixture") or "mixture.wav")
    array_file = (truth.get("array") or {}).get("file")
    found = find_data_file(array_file, folder) if array_file else None
    seed = truth.get("seed")
    labels = labels or tuple(truth.get("labels") if isinstance(truth.get("labels"), list) else ())
    return BatchInput(folder.name, given, audio.resolve(), truth_path.resolve(),
                      str(found.resolve()) if found else None, seed if isinstance(seed, int) else None,
                      tuple(str(label) for label in labels))


def collect_inputs(items: list[str]) -> list[BatchInput]:
    """Read the command line's inputs into a list of :class:`BatchInput` with unique names.

    Raises
    ------
    InputError
        A missing input, or a folder that holds no ``truth.json``.
    """
    found: list[BatchInput] = []
    for item in items:
        p = Path(item).expanduser()
        if p.is_dir():
            if not (p / "truth.json").is_file():
                raise InputError(f"{item}: a folder input is a scene folder (mixture.wav and truth.json from "
                                 f"`flowears simulate`); this one holds no truth.json")
            found.append(_scene(p.resolve(), item))
        elif p.name == "truth.json":
            found.append(_scene(p.resolve().parent, item))
        elif p.is_file() and p.suffix.lower() in INDEX_SUFFIXES:
            found.extend(_scene(folder, str(folder), labels) for folder, labels in read_suite_index(p))
        elif p.is_file():
            found.append(BatchInput(p.stem, item, p.resolve()))
        else:
            raise InputError(f"{item}: no such file or folder")
    seen: dict[str, int] = {}
    unique = []
    for inp in found:  # two inputs of one name (a/mixture.wav, b/mixture.wav): number the later ones
        n = seen.get(inp.name, 0)
        seen[inp.name] = n + 1
        unique.append(inp if n == 0 else replace(inp, name=f"{inp.name}-{n + 1}"))
    return unique
