"""Reading what a run wrote (``tracks.jsonl``, ``potentials.jsonl``, WAVs) and the simulator's ``truth.json``.

Every error is an :class:`EvalError` whose message names the file and says what to do, on one line.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flowears.evaluate.geometry import listening_side


class EvalError(ValueError):
    """A file needed for evaluation or plotting is missing or malformed (message: file and remedy)."""


@dataclass
class SourceTruth:
    """One true source, sampled on the truth timeline.

    Attributes
    ----------
    name : str
        The scene's name for the source.
    direction : numpy.ndarray
        ``(K, 3)`` float64 unit vectors in the array frame (x forward, y left, z up); for a planar array,
        on the side the localizers report (:func:`~flowears.evaluate.geometry.listening_side`).
    active : numpy.ndarray
        ``(K,)`` bool, the source is emitting (speech activity).
    distance : numpy.ndarray or None
        ``(K,)`` metres from the array centre.
    text : str or None
        What the source says, for word error rates.
    files : dict of str to pathlib.Path
        ``"dry"``, ``"reverberant"``, ``"direct"`` signals (absolute paths) when the truth names them.
    """

    name: str
    direction: np.ndarray
    active: np.ndarray
    distance: np.ndarray | None = None
    text: str | None = None
    files: dict[str, Path] = field(default_factory=dict)


@dataclass
class Truth:
    """Ground truth of a simulated scene (see the shared contract for ``truth.json``).

    Attributes
    ----------
    t : numpy.ndarray
        ``(K,)`` seconds, the truth timeline (every ``frame_period`` seconds from 0).
    frame_period : float
        Seconds between truth samples (0.01).
    sources : list of SourceTruth
        The true sources, each on the timeline ``t``.
    sample_rate : float or None
        Hz of the audio files.
    reference_mic : int
        Mixture channel whose images ``reverberant``/``direct`` are.
    mixture : pathlib.Path or None
        The multichannel input (absolute path).
    path : pathlib.Path or None
        The ``truth.json`` read.
    raw : dict
        The whole JSON document.
    """

    t: np.ndarray
    frame_period: float
    sources: list[SourceTruth]
    sample_rate: float | None = None
    reference_mic: int = 0
    mixture: Path | None = None
    path: Path | None = None
    raw: dict = field(default_factory=dict)

    @property
    def directions(self) -> np.ndarray:
        """``(J, K, 3)`` unit vectors of all sources."""
        if not self.sources:
            return np.zeros((0, self.t.size, 3))
        return np.stack([s.direction for s in self.sources])

    @property
    def active(self) -> np.ndarray:
        """``(J, K)`` bool activity of all sources."""
        if not self.sources:
            return np.zeros((0, self.t.size), bool)
        return np.stack([s.active for s in self.sources])


@dataclass
class Tracks:
    """Tracked sources of a run, flattened to one row per (frame, track).

    Attributes
    ----------
    frame_t : numpy.ndarray
        ``(L,)`` seconds, the time of every frame listed in the file, increasing.
    entry_frame : numpy.ndarray
        ``(E,)`` int, index into ``frame_t`` of each entry.
    ids : numpy.ndarray
        ``(E,)`` int track ids.
    xyz : numpy.ndarray
        ``(E, 3)`` float64 unit vectors, array frame.
    activity : numpy.ndarray
        ``(E,)`` float64 probability that the track is active.
    period : float
        Seconds between frames (from ``run.json``'s hop and sample rate, else the median spacing).
    """

    frame_t: np.ndarray
    entry_frame: np.ndarray
    ids: np.ndarray
    xyz: np.ndarray
    activity: np.ndarray
    period: float


@dataclass
class Potentials:
    """Potential sources of a run, one row per (frame, potential).

    Attributes
    ----------
    t : numpy.ndarray
        ``(E,)`` seconds of each entry's frame.
    xyz : numpy.ndarray
        ``(E, 3)`` unit vectors, array frame.
    energy, probability : numpy.ndarray
        ``(E,)`` float64.
    """

    t: np.ndarray
    xyz: np.ndarray
    energy: np.ndarray
    probability: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    """Normalise rows to unit length (rows of zeros stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _read_jsonl(path: Path, what: str) -> list[dict]:
    """Read a JSON-lines file; errors name the file and line."""
    if not path.is_file():
        raise EvalError(f"{path}: no such file; {what}")
    rows = []
    with path.open() as fh:
        for lineno, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                raise EvalError(f"{path}:{lineno}: not valid JSON ({exc.msg}); "
                                "rewrite it or rerun the graph") from None
            if not isinstance(row, dict):
                raise EvalError(f"{path}:{lineno}: each line must be a JSON object with 't' and a list")
            rows.append((lineno, row))
    return rows


def _xyz_of(item: dict, path: Path, lineno: int) -> list[float]:
    """A direction from ``x, y, z`` or, failing that, ``azimuth``/``elevation`` in degrees."""
    if all(k in item for k in ("x", "y", "z")):
        return [float(item["x"]), float(item["y"]), float(item["z"])]
    if "azimuth" in item and "elevation" in item:
        az, el = np.radians(float(item["azimuth"])), np.radians(float(item["elevation"]))
        return [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
    raise EvalError(f"{path}:{lineno}: an entry has neither x, y, z nor azimuth, elevation")


def _frame_time(row: dict, path: Path, lineno: int, fallback_period: float | None) -> float:
    if "t" in row:
        return float(row["t"])
    if "frame" in row and fallback_period:
        return float(row["frame"]) * fallback_period
    raise EvalError(f"{path}:{lineno}: a frame needs 't' (seconds on the input timeline)")


def read_run_info(run_dir: Path) -> dict[str, Any]:
    """``RUN_DIR/run.json`` as a dict, or ``{}`` when the run did not write one."""
    path = Path(run_dir) / "run.json"
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise EvalError(f"{path}: cannot read run description ({exc}); rerun the graph") from None
    return data if isinstance(data, dict) else {}


def _period_of(run_dir: Path, frame_t: np.ndarray) -> float:
    info = read_run_info(run_dir)
    try:
        period = float(info["hop"]) / float(info["sample_rate"])
        if period > 0:
            return period
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        pass
    if frame_t.size > 1:
        return float(np.median(np.diff(frame_t)))
    return 512 / 48000.0


def load_tracks(run_dir: str | Path, path: str | Path | None = None) -> Tracks:
    """Read ``RUN_DIR/tracks.jsonl`` (or ``path``).

    Returns
    -------
    Tracks
        Frames sorted by time; entries with ``id`` < 0 (empty slots) are dropped.
    """
    run_dir = Path(run_dir)
    path = Path(path) if path is not None else run_dir / "tracks.jsonl"
    rows = _read_jsonl(path, "run a graph that writes tracks (graphs/manyears.yaml) with output RUN_DIR")
    times, ef, ids, xyz, act = [], [], [], [], []
    for lineno, row in rows:
        times.append(_frame_time(row, path, lineno, None))
        srcs = row.get("sources", [])
        if not isinstance(srcs, list):
            raise EvalError(f"{path}:{lineno}: 'sources' must be a list")
        for s in srcs:
            if not isinstance(s, dict) or "id" not in s:
                raise EvalError(f"{path}:{lineno}: every source needs an 'id'")
            if int(s["id"]) < 0:
                continue
            ef.append(len(times) - 1)
            ids.append(int(s["id"]))
            xyz.append(_xyz_of(s, path, lineno))
            act.append(float(s.get("activity", 1.0)))
    frame_t = np.asarray(times, float)
    entry_frame = np.asarray(ef, int)
    order = np.argsort(frame_t, kind="stable")
    if np.any(order != np.arange(order.size)):  # out-of-order lines: renumber the frames
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        frame_t = frame_t[order]
        entry_frame = rank[entry_frame] if entry_frame.size else entry_frame
    e_order = np.argsort(entry_frame, kind="stable")
    return Tracks(
        frame_t=frame_t,
        entry_frame=entry_frame[e_order],
        ids=np.asarray(ids, int)[e_order],
        xyz=_unit(np.asarray(xyz, float).reshape(-1, 3))[e_order],
        activity=np.asarray(act, float)[e_order],
        period=_period_of(run_dir, frame_t),
    )


def load_potentials(run_dir: str | Path, path: str | Path | None = None) -> Potentials | None:
    """Read ``RUN_DIR/potentials.jsonl`` (or ``path``); ``None`` when the run did not write one."""
    run_dir = Path(run_dir)
    path = Path(path) if path is not None else run_dir / "potentials.jsonl"
    if not path.is_file():
        return None
    rows = _read_jsonl(path, "")
    t, xyz, en, pr = [], [], [], []
    for lineno, row in rows:
        tt = _frame_time(row, path, lineno, None)
        pots = row.get("potentials", [])
        if not isinstance(pots, list):
            raise EvalError(f"{path}:{lineno}: 'potentials' must be a list")
        for p in pots:
            if not isinstance(p, dict):
                raise EvalError(f"{path}:{lineno}: every potential must be an object")
            t.append(tt)
            xyz.append(_xyz_of(p, path, lineno))
            en.append(float(p.get("energy", np.nan)))
            pr.append(float(p.get("probability", np.nan)))
    return Potentials(np.asarray(t, float), _unit(np.asarray(xyz, float).reshape(-1, 3)),
                      np.asarray(en, float), np.asarray(pr, float))


def _resolve(base: Path, name: Any) -> Path | None:
    if not isinstance(name, str) or not name:
        return None
    p = Path(name)
    return p if p.is_absolute() else base / p


def load_truth(truth: str | Path | dict, base: str | Path | None = None) -> Truth:
    """Read a ground truth written by ``flowears simulate``.

    Parameters
    ----------
    truth : str, pathlib.Path or dict
        ``truth.json``, a folder holding one, or the parsed document.
    base : str or pathlib.Path, optional
        Folder that relative audio paths are relative to (default: the file's folder, or the working folder
        for a dict).
    """
    path: Path | None = None
    if isinstance(truth, dict):
        data = truth
        base_dir = Path(base) if base is not None else Path.cwd()
    else:
        path = Path(truth)
        if path.is_dir():
            path = path / "truth.json"
        if not path.is_file():
            raise EvalError(f"{path}: no such ground-truth file; simulate a scene with "
                            "`flowears simulate scene.yaml -o DIR` and pass --truth DIR/truth.json")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise EvalError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg}); regenerate it") from None
        base_dir = Path(base) if base is not None else path.parent
    where = str(path) if path else "truth"
    if not isinstance(data, dict) or not isinstance(data.get("sources"), list):
        raise EvalError(f"{where}: a ground truth needs a 'sources' list (see docs/evaluate.md)")
    period = float(data.get("frame_period", 0.01))
    array = data.get("array")
    normal = listening_side(array.get("positions") if isinstance(array, dict) else None)
    sources: list[SourceTruth] = []
    k_len = None
    for i, s in enumerate(data["sources"]):
        name = str(s.get("name", f"s{i + 1}")) if isinstance(s, dict) else f"s{i + 1}"
        if not isinstance(s, dict):
            raise EvalError(f"{where}: source {i} must be an object")
        if "direction" in s:
            d = np.asarray(s["direction"], float)
        elif "azimuth" in s and "elevation" in s:
            az = np.radians(np.asarray(s["azimuth"], float))
            el = np.radians(np.asarray(s["elevation"], float))
            d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
        else:
            raise EvalError(f"{where}: source {name!r} has no 'direction' (or azimuth/elevation) per frame")
        d = d.reshape(-1, 3)
        active = np.asarray(s.get("active", [True] * len(d)), bool).reshape(-1)
        if active.size != len(d):
            raise EvalError(f"{where}: source {name!r} has {len(d)} directions "
                            f"but {active.size} 'active' values")
        if k_len is None:
            k_len = len(d)
        elif len(d) != k_len:
            raise EvalError(f"{where}: source {name!r} has {len(d)} frames, the first source {k_len}; "
                            "all sources must share the timeline")
        dist = np.asarray(s["distance"], float) if "distance" in s else None
        files = {k: p for k in ("dry", "reverberant", "direct") if (p := _resolve(base_dir, s.get(k)))}
        text = s.get("text")
        text = text if isinstance(text, str) else None
        d = _unit(d)
        if normal is not None:   # a planar array: the truth on the side its localizers report
            from flowears.blocks.loc.planar import fold_to_side

            d = fold_to_side(d, normal)
        sources.append(SourceTruth(name, d, active, dist, text, files))
    k_len = k_len or 0
    if sources and "t" in data["sources"][0]:
        t = np.asarray(data["sources"][0]["t"], float)
        if t.size != k_len:
            t = np.arange(k_len) * period
    else:
        t = np.arange(k_len) * period
    sr = data.get("sample_rate")
    return Truth(t=t, frame_period=period, sources=sources, sample_rate=float(sr) if sr else None,
                 reference_mic=int(data.get("reference_mic", 0)),
                 mixture=_resolve(base_dir, data.get("mixture")),
                 path=path, raw=data)


def read_wav(path: Path) -> tuple[np.ndarray, float]:
    """Read a WAV as float64.

    Returns
    -------
    samples : numpy.ndarray
        ``(n,)`` for mono, ``(n, channels)`` otherwise.
    sample_rate : float
        Hz.
    """
    import soundfile as sf

    try:
        x, fs = sf.read(str(path), dtype="float64", always_2d=False)
    except Exception as exc:  # soundfile raises its own LibsndfileError, RuntimeError or OSError
        raise EvalError(f"{path}: cannot read audio ({exc}); regenerate the file") from None
    return x, float(fs)
