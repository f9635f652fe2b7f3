"""Microphone array geometry files (``hardware/arrays/*.yaml``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flowears.params import ParamError
from flowears.paths import find_data_file
from flowears.yamlpos import TextFileError, display_path, read_text, safe_load

SPEED_OF_SOUND = 343.0  # m/s, the reference implementation's value
MIN_SPACING = 1e-3      # m: two microphones closer than this are one position written twice
MAX_COORDINATE = 1e3    # m: beyond this the numbers are not metres (and distances overflow)


def _kind(value: Any) -> str:
    return {dict: "mapping", list: "list", str: "string", bool: "boolean", type(None): "null"}.get(
        type(value), type(value).__name__)


def check_positions(rows: Any) -> np.ndarray:
    """Microphone positions as an ``(M, 3)`` float64 array in metres, or a ``ValueError`` saying which is wrong.

    Parameters
    ----------
    rows : list
        ``M >= 2`` entries ``[x, y, z]`` of numbers (metres).

    Raises
    ------
    ValueError
        Naming the microphone (counted from 0): not three numbers, a NaN or infinite coordinate, one
        beyond :data:`MAX_COORDINATE`, or two microphones closer than :data:`MIN_SPACING`.
    """
    if not isinstance(rows, list):
        raise ValueError(f"needs a list of [x, y, z] positions in metres, got a {_kind(rows)}")
    for i, m in enumerate(rows):
        if not (isinstance(m, list) and len(m) == 3):
            raise ValueError(f"microphone {i} (counting from 0) must be [x, y, z] in metres, got {m!r}")
        for axis, v in zip("xyz", m):
            if isinstance(v, bool) or not isinstance(v, int | float):
                hint = ""
                if isinstance(v, str):
                    try:
                        float(v)
                        hint = " (a number in quotes is a string: remove the quotes)"
                    except ValueError:
                        hint = " (write a plain number, e.g. 0.05 or 5e-2, without a unit)"
                raise ValueError(f"microphone {i} (counting from 0): {axis} = {v!r} is not a number in "
                                 f"metres{hint}")
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"microphone {i} (counting from 0): {axis} = {v} is not a finite number; "
                                 f"give its position in metres")
            if abs(v) > MAX_COORDINATE:  # ints too: a YAML integer may be too large for a float
                shown = f"{v:g}" if isinstance(v, float) or abs(v) < 10 ** 15 else f"a {len(str(v))}-digit number"
                raise ValueError(f"microphone {i} (counting from 0): {axis} = {shown} is beyond "
                                 f"±{MAX_COORDINATE:g} m; positions are in metres (divide millimetres by 1000)")
    if len(rows) < 2:
        raise ValueError(f"an array needs at least 2 microphones, found {len(rows)}")
    pos = np.asarray(rows, dtype=np.float64)
    d = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1))
    d[np.tril_indices(len(pos))] = np.inf
    i, j = np.unravel_index(np.argmin(d), d.shape)
    if d[i, j] < MIN_SPACING:
        raise ValueError(f"microphones {i} and {j} (counting from 0) are {d[i, j] * 1e3:.2f} mm apart, closer "
                         f"than {MIN_SPACING * 1e3:g} mm: one position written twice? give each microphone "
                         f"its own position")
    return pos


@dataclass(frozen=True, eq=False)
class MicArray:
    """A microphone array: positions in metres in the array's own frame.

    Attributes
    ----------
    name : str
        Short name (the file's ``name:`` or its stem).
    positions : numpy.ndarray
        ``(M, 3)`` float64, metres, relative to the array centre; axes as the
        file documents (flowears convention: x forward, y left, z up).
    path : pathlib.Path or None
        The file it was read from.
    doc : str
        What the file says about the array.
    """

    name: str
    positions: np.ndarray
    path: Path | None = None
    doc: str = ""

    @property
    def count(self) -> int:
        """Number of microphones M."""
        return int(self.positions.shape[0])

    @property
    def aperture(self) -> float:
        """Largest distance between two microphones, metres."""
        d = self.positions[:, None, :] - self.positions[None, :, :]
        return float(np.sqrt((d ** 2).sum(-1)).max())

    def __repr__(self) -> str:
        return f"MicArray({self.name!r}, M={self.count})"

    @classmethod
    def load(cls, path: str | Path) -> MicArray:
        """Read a geometry file.

        The file is YAML (UTF-8; YAML 1.2 numbers such as ``1e-3`` allowed) with
        ``microphones:`` a list of ``[x, y, z]`` in metres (or mappings with
        ``position:``), and optional ``name``, ``doc``.

        Raises
        ------
        ValueError
            With the file name, the microphone index (from 0) and what is wrong.
        """
        path = Path(path)
        shown = display_path(path)
        try:
            text = read_text(Path(shown), "array file", audio_hint="give the array's geometry file "
                             "(hardware/arrays/NAME.yaml), and the audio file as the graph's input")
        except TextFileError as exc:
            where = f"{shown}:{exc.line}:{exc.col}: " if exc.line else ""
            raise ValueError(f"{where}{exc}" + (f"; {exc.hint}" if exc.hint else "")) from None
        try:
            data = safe_load(text)
        except yaml.reader.ReaderError as exc:
            before = text[:exc.position]
            raise ValueError(f"{shown}:{before.count(chr(10)) + 1}:{exc.position - before.rfind(chr(10))}: control "
                             f"character 0x{exc.character:02X} is not allowed in YAML text") from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"{shown}:{mark.line + 1}:{mark.column + 1}" if mark else shown
            problem = getattr(exc, "problem", None) or "syntax error"
            raise ValueError(f"{where}: not valid YAML ({problem}); check indentation, colons and "
                             f"brackets there") from None
        need = "an array file is a mapping with 'microphones:', a list of [x, y, z] in metres"
        if data is None:
            raise ValueError(f"{shown}: the file is empty; {need}")
        if not isinstance(data, dict):
            raise ValueError(f"{shown}: holds a {_kind(data)}; {need}")
        if "microphones" not in data:
            raise ValueError(f"{shown}: no 'microphones:' key (keys: {', '.join(map(str, data)) or 'none'}); "
                             f"{need}")
        mics = data["microphones"]
        if not isinstance(mics, list):
            raise ValueError(f"{shown}: 'microphones:' is a {_kind(mics)}; it must be a list of [x, y, z] "
                             f"in metres")
        for i, m in enumerate(mics):
            if isinstance(m, dict) and "position" not in m:
                raise ValueError(f"{shown}: microphone {i} (counting from 0) is a mapping without 'position: "
                                 f"[x, y, z]' (keys: {', '.join(map(str, m)) or 'none'})")
        rows = [m["position"] if isinstance(m, dict) else m for m in mics]
        try:
            pos = check_positions(rows)
        except ValueError as exc:
            raise ValueError(f"{shown}: {exc}") from None
        return cls(str(data.get("name", path.stem)), pos, path, str(data.get("doc", "")))

    @classmethod
    def from_param(cls, value: Any, resolve: Callable[[str], Path] | None = None) -> MicArray:
        """Accept a path to a geometry file, a bare name from ``hardware/arrays``, or a list of positions."""
        if isinstance(value, MicArray):
            return value
        if isinstance(value, list):
            try:
                return cls("inline", check_positions(value))
            except ValueError as exc:
                raise ParamError(f"inline positions: {exc}") from None
        if not isinstance(value, str):
            raise ParamError(f"needs an array file path or a list of positions, got {value!r}")
        candidates = [value]
        if "/" not in value and not value.endswith((".yaml", ".yml")):
            candidates.append(f"hardware/arrays/{value}.yaml")
        for cand in candidates:
            path = resolve(cand) if resolve else find_data_file(cand)
            if path is not None and Path(path).exists():
                try:
                    return cls.load(path)
                except ValueError as exc:
                    raise ParamError(str(exc)) from None
        known = sorted(p.stem for p in (find_data_file("hardware/arrays") or Path("/nonexistent")).glob("*.yaml"))
        raise ParamError(f"no array file {value!r}; known arrays: {', '.join(known) or 'none'}")

    def delays(self, directions: np.ndarray, sample_rate: float, c: float = SPEED_OF_SOUND) -> np.ndarray:
        """Far-field arrival delays of plane waves from ``directions``.

        Parameters
        ----------
        directions : numpy.ndarray
            ``(..., 3)`` unit vectors pointing from the array towards the source.
        sample_rate : float
            Hz.
        c : float
            Speed of sound, m/s.

        Returns
        -------
        numpy.ndarray
            ``(..., M)`` delays in samples relative to the array centre (negative:
            the microphone hears the wave before the centre does).
        """
        return -(directions @ self.positions.T) * (sample_rate / c)
