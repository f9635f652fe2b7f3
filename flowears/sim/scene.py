"""Scene files (YAML) for ``flowears simulate``: schema, checks, and errors that name file:line:col and key.

The format is documented in ``docs/simulate.md``; every key is read here, and a key not listed is an error.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flowears.arrays import MicArray
from flowears.diagnostics import GraphError, Pos, did_you_mean
from flowears.params import ParamError
from flowears.paths import find_data_file
from flowears.sim.geometry import ArrayPose, Trajectory, Waypoint, rotation_matrix
from flowears.yamlpos import YList, YMap, load_yaml

SCENE_VERSION = 1
WALLS = ("west", "east", "south", "north", "floor", "ceiling")
ENGINES = ("auto", "espeak", "fallback")
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


class SceneError(ValueError):
    """A scene file problem; the message starts with ``file:line:col:`` and names the key."""


# --------------------------------------------------------------------------------------------- schema


@dataclass(frozen=True)
class RoomSpec:
    """Shoebox room: ``dimensions`` (m); ``rt60`` target (s) or ``absorption`` (energy coefficient,
    one value or one per wall); ``max_order`` of the image-source model (None: from the absorption)."""

    dimensions: tuple[float, float, float]
    rt60: float | None
    absorption: float | dict[str, float] | None
    max_order: int | None
    where: str = ""  # file:line:col of the rt60 (or absorption) value, for errors found later


@dataclass(frozen=True)
class ArraySpec:
    """The microphone array and its pose; ``file`` as written in the scene, ``mics`` the geometry."""

    file: str
    mics: MicArray
    position: tuple[float, float, float]
    yaw: float
    pitch: float
    roll: float
    reference_mic: int

    @property
    def pose(self) -> ArrayPose:
        return ArrayPose(np.asarray(self.position, dtype=np.float64),
                         rotation_matrix(self.yaw, self.pitch, self.roll))

    def mic_room_positions(self) -> np.ndarray:
        """``(M, 3)`` microphone positions in the room, metres."""
        return self.pose.to_room(self.mics.positions)


@dataclass(frozen=True)
class SpeechSpec:
    """Built-in speech: sentences spoken one after the other from ``start`` (s), ``pause`` (s) apart."""

    voice: str
    sentences: tuple[str, ...]
    start: float
    pause: float
    rate: int
    engine: str


@dataclass(frozen=True)
class SignalSpec:
    """A sound file played from ``start`` (s); ``channel`` of a multichannel file; optionally looped."""

    file: Path
    start: float
    channel: int
    loop: bool
    text: str | None


@dataclass(frozen=True)
class SourceSpec:
    """One sound source: what it emits, how loud at the reference microphone, and where it is."""

    name: str
    speech: SpeechSpec | None
    signal: SignalSpec | None
    level_db: float
    trajectory: Trajectory
    where: str


@dataclass(frozen=True)
class FanSpec:
    """A point noise source: broadband noise plus tones (Hz, dB relative to the broadband power)."""

    level_db: float
    position: Trajectory
    tones: tuple[tuple[float, float], ...]
    cutoff: float


@dataclass(frozen=True)
class NoiseSpec:
    """Background noise scaled to ``snr_db`` at the reference microphone; component levels are relative."""

    snr_db: float | None
    diffuse: float | None
    fan: FanSpec | None
    sensor: float | None


@dataclass(frozen=True)
class Scene:
    """A whole scene file, checked."""

    path: Path
    name: str
    doc: str
    sample_rate: int
    duration: float
    seed: int
    room: RoomSpec
    array: ArraySpec
    sources: tuple[SourceSpec, ...]
    noise: NoiseSpec
    text: str = field(repr=False, default="")
    labels: tuple[str, ...] = ()  # class labels (static, moving, ..., the array), for grouping results

    @property
    def samples(self) -> int:
        return int(round(self.duration * self.sample_rate))


DEFAULT_TONES = ((120.0, 0.0), (240.0, -6.0), (360.0, -10.0))

# --------------------------------------------------------------------------------------------- reader


class _Node:
    """A value read from the scene file, with its position and key path for messages."""

    def __init__(self, value: Any, pos: Pos | None, path: str, file: str) -> None:
        self.value, self.pos, self.path, self.file = value, pos, path, file

    def error(self, message: str) -> SceneError:
        where = str(self.pos) if self.pos else self.file
        return SceneError(f"{where}: {self.path}: {message}")

    def fields(self, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> dict[str, _Node]:
        """Check a mapping's keys and return its values by key."""
        if not isinstance(self.value, dict):
            raise self.error(f"needs a mapping with keys {', '.join(allowed)}, got {_show(self.value)}")
        out = {}
        for key, val in self.value.items():
            kpos = self.value.key_pos.get(key, self.pos) if isinstance(self.value, YMap) else self.pos
            if key not in allowed:
                hint = did_you_mean(str(key), allowed)
                where = str(kpos) if kpos else self.file
                raise SceneError(f"{where}: {self._join(key)}: unknown key"
                                 + (f"; {hint}" if hint else f"; allowed keys: {', '.join(allowed)}"))
            vpos = self.value.val_pos.get(key, self.pos) if isinstance(self.value, YMap) else self.pos
            out[key] = _Node(val, vpos, self._join(key), self.file)
        for key in required:
            if key not in out:
                raise self.error(f"missing key '{key}'")
        return out

    def items(self) -> list[_Node]:
        if not isinstance(self.value, list):
            raise self.error(f"needs a list, got {_show(self.value)}")
        poss = self.value.item_pos if isinstance(self.value, YList) else [self.pos] * len(self.value)
        return [_Node(v, p, f"{self.path}[{i}]", self.file) for i, (v, p) in enumerate(zip(self.value, poss))]

    def _join(self, key: Any) -> str:
        return f"{self.path}.{key}" if self.path else str(key)

    def number(self, *, gt: float | None = None, ge: float | None = None, le: float | None = None,
               lt: float | None = None, unit: str = "") -> float:
        v = self.value
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.error(f"needs a number{f' in {unit}' if unit else ''}, got {_show(v)}")
        for bound, ok, text in ((gt, lambda b: v > b, ">"), (ge, lambda b: v >= b, ">="),
                                (le, lambda b: v <= b, "<="), (lt, lambda b: v < b, "<")):
            if bound is not None and not ok(bound):
                raise self.error(f"must be {text} {bound:g}{f' {unit}' if unit else ''}, got {v:g}")
        return float(v)

    def integer(self, *, ge: int | None = None, le: int | None = None) -> int:
        v = self.value
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(f"needs an integer, got {_show(v)}")
        if (ge is not None and v < ge) or (le is not None and v > le):
            raise self.error(f"must be between {ge} and {le}, got {v}")
        return int(v)

    def string(self) -> str:
        if not isinstance(self.value, str) or not self.value.strip():
            raise self.error(f"needs a non-empty string, got {_show(self.value)}")
        return self.value

    def boolean(self) -> bool:
        if not isinstance(self.value, bool):
            raise self.error(f"needs true or false, got {_show(self.value)}")
        return self.value

    def vector(self, n: int = 3, unit: str = "m") -> tuple[float, ...]:
        items = self.items() if isinstance(self.value, list) else None
        if items is None or len(items) != n:
            raise self.error(f"needs a list of {n} numbers ({unit}), got {_show(self.value)}")
        return tuple(i.number(unit=unit) for i in items)


def _show(v: Any) -> str:
    if v is None:
        return "nothing (null)"
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, list):
        return f"a list of {len(v)}"
    return repr(v)


# --------------------------------------------------------------------------------------------- parsing


def load_scene(path: str | Path) -> Scene:
    """Read and check a scene file.

    Raises
    ------
    SceneError
        ``file:line:col: key.path: what is wrong`` for the first problem found.
    """
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SceneError(f"{file}: cannot read the scene file: {exc.strerror}") from None
    try:
        data = load_yaml(text, file)
    except GraphError as exc:
        d = exc.diagnostics[0]
        raise SceneError(f"{d.pos or file}: {d.message}") from None
    root = _Node(data, getattr(data, "pos", Pos(file, 1, 1)), "", file)
    top = root.fields(("scene", "name", "doc", "labels", "sample_rate", "duration", "seed", "room", "array",
                       "sources", "noise"), required=("duration", "room", "array", "sources"))
    if "scene" in top and top["scene"].integer() != SCENE_VERSION:
        raise top["scene"].error(f"this flowears reads scene format {SCENE_VERSION}")
    fs = top["sample_rate"].integer(ge=8000, le=192000) if "sample_rate" in top else 48000
    duration = top["duration"].number(gt=0, le=3600, unit="s")
    seed = top["seed"].integer(ge=0, le=2**32 - 1) if "seed" in top else 0
    room = _room(top["room"])
    array = _array(top["array"], room, path)
    src_nodes = top["sources"].items()
    if not src_nodes:
        raise top["sources"].error("needs at least one source")
    sources = []
    for node in src_nodes:
        src = _source(node, array, room, path, duration)
        if any(s.name == src.name for s in sources):
            raise node.error(f"source name {src.name!r} is used twice")
        sources.append(src)
    noise = _noise(top["noise"], array, room, duration) if "noise" in top else NoiseSpec(None, None, None, None)
    name = top["name"].string() if "name" in top else path.stem
    doc = top["doc"].string() if "doc" in top else ""
    labels: tuple[str, ...] = ()
    if "labels" in top:
        labels = tuple(n.string() for n in top["labels"].items())
        for n, label in zip(top["labels"].items(), labels):
            if not _NAME.match(label):
                raise n.error(f"{label!r} must be a plain label (letters, digits, _ . -)")
    return Scene(path, name, doc, fs, duration, seed, room, array, tuple(sources), noise, text, labels)


def _room(node: _Node) -> RoomSpec:
    f = node.fields(("dimensions", "rt60", "absorption", "max_order"), required=("dimensions",))
    dims = f["dimensions"].vector(3, "m")
    if min(dims) <= 0 or max(dims) > 100:
        raise f["dimensions"].error(f"each dimension must be in (0, 100] m, got {list(dims)}")
    if ("rt60" in f) == ("absorption" in f):
        raise node.error("give either 'rt60' (target reverberation time, s) or 'absorption' "
                         "(energy absorption coefficient of the walls), not both or neither")
    rt60 = f["rt60"].number(ge=0.05, le=5.0, unit="s") if "rt60" in f else None
    absorption: float | dict[str, float] | None = None
    if "absorption" in f:
        a = f["absorption"]
        if isinstance(a.value, dict):
            walls = a.fields(WALLS, required=WALLS)
            absorption = {w: walls[w].number(gt=0, le=1) for w in WALLS}
        else:
            absorption = a.number(gt=0, le=1)
    max_order = f["max_order"].integer(ge=0, le=150) if "max_order" in f else None
    key = f["rt60"] if "rt60" in f else f["absorption"]
    return RoomSpec(dims, rt60, absorption, max_order, str(key.pos or key.file))


def _array(node: _Node, room: RoomSpec, scene_path: Path) -> ArraySpec:
    f = node.fields(("file", "position", "orientation", "reference_mic"), required=("file", "position"))
    fname = f["file"].string()
    try:
        mics = MicArray.from_param(fname, resolve=lambda p: find_data_file(p, scene_path.parent))
    except ParamError as exc:
        raise f["file"].error(str(exc)) from None
    pos = f["position"].vector(3, "m")
    yaw = pitch = roll = 0.0
    if "orientation" in f:
        o = f["orientation"].fields(("yaw", "pitch", "roll"))
        yaw = o["yaw"].number(ge=-360, le=360, unit="deg") if "yaw" in o else 0.0
        pitch = o["pitch"].number(ge=-90, le=90, unit="deg") if "pitch" in o else 0.0
        roll = o["roll"].number(ge=-180, le=180, unit="deg") if "roll" in o else 0.0
    ref = f["reference_mic"].integer(ge=0, le=mics.count - 1) if "reference_mic" in f else 0
    spec = ArraySpec(fname, mics, pos, yaw, pitch, roll, ref)
    for i, m in enumerate(spec.mic_room_positions()):
        if not _inside(m, room):
            raise f["position"].error(f"microphone {i} is at {_fmt(m)} m, outside the room "
                                      f"{_fmt(room.dimensions)} m")
    return spec


def _inside(p: np.ndarray, room: RoomSpec, margin: float = 0.01) -> bool:
    return bool(np.all(p >= margin) and np.all(p <= np.asarray(room.dimensions) - margin))


def _fmt(v: Any) -> str:
    return "[" + ", ".join(f"{float(x):.3g}" for x in v) + "]"


def _waypoint(node: _Node, t: float, keys: tuple[str, ...] = ()) -> Waypoint:
    """A position: ``[x, y, z]`` (room, m), ``{xyz: [..]}``, or ``{azimuth, elevation, distance}``."""
    if isinstance(node.value, list):
        return Waypoint(t, "room", node.vector(3, "m"))
    f = node.fields(keys + ("xyz", "azimuth", "elevation", "distance"))
    if "xyz" in f:
        extra = [k for k in ("azimuth", "elevation", "distance") if k in f]
        if extra:
            raise node.error(f"give either 'xyz' (room coordinates) or azimuth/elevation/distance, "
                             f"not both ('{extra[0]}')")
        return Waypoint(t, "room", f["xyz"].vector(3, "m"))
    if "azimuth" not in f or "distance" not in f:
        raise node.error("a position needs 'xyz: [x, y, z]' (room, m) or 'azimuth' and 'distance' "
                         "(and optionally 'elevation') relative to the array")
    az = f["azimuth"].number(ge=-720, le=720, unit="deg")
    el = f["elevation"].number(ge=-90, le=90, unit="deg") if "elevation" in f else 0.0
    dist = f["distance"].number(gt=0, le=100, unit="m")
    return Waypoint(t, "relative", (az, el, dist))


def _trajectory(f: dict[str, _Node], owner: _Node, array: ArraySpec, room: RoomSpec,
                duration: float) -> Trajectory:
    if ("position" in f) == ("path" in f):
        raise owner.error("give either 'position' (static) or 'path' (timed waypoints), not both or neither")
    if "position" in f:
        wps, nodes = [_waypoint(f["position"], 0.0)], [f["position"]]
    else:
        nodes = f["path"].items()
        if not nodes:
            raise f["path"].error("needs at least one waypoint {t: s, ...}")
        wps = []
        for n in nodes:
            if not isinstance(n.value, dict) or "t" not in n.value:
                raise n.error("a waypoint needs 't' (s) and a position (xyz, or azimuth/elevation/distance)")
            t = _Node(n.value["t"], n.value.val_pos.get("t", n.pos) if isinstance(n.value, YMap) else n.pos,
                      f"{n.path}.t", n.file).number(ge=0, unit="s")
            if wps and t <= wps[-1].t:
                raise n.error(f"waypoint times must increase, got t={t:g} after t={wps[-1].t:g}")
            wps.append(_waypoint(n, t, keys=("t",)))
        if len({w.kind for w in wps}) > 1:
            raise f["path"].error("all waypoints of a path must use the same kind of position "
                                  "(all xyz, or all azimuth/elevation/distance)")
    traj = Trajectory(tuple(wps))
    # check every waypoint, and the path in between, stays in the room
    ts = np.unique(np.concatenate([[w.t for w in wps], np.linspace(0.0, max(duration, wps[-1].t), 201)]))
    pts = traj.room_positions(ts, array.pose)
    # all points at once (one rotation, not one per point); the first bad one is reported, as before
    outside = np.any(pts < 0.01, axis=1) | np.any(pts > np.asarray(room.dimensions) - 0.01, axis=1)
    near = np.min(np.linalg.norm(pts[:, None, :] - array.mic_room_positions()[None], axis=2), axis=1) < 0.05
    bad = np.flatnonzero(outside | near)
    if bad.size:
        k = int(bad[0])
        p, t = pts[k], ts[k]
        node = nodes[int(np.clip(np.searchsorted([w.t for w in wps], t), 0, len(nodes) - 1))]
        if outside[k]:
            raise node.error(f"the position at t={t:.2f} s is {_fmt(p)} m, outside the room "
                             f"{_fmt(room.dimensions)} m")
        raise node.error(f"the position at t={t:.2f} s is within 5 cm of a microphone")
    return traj


def _source(node: _Node, array: ArraySpec, room: RoomSpec, scene_path: Path, duration: float) -> SourceSpec:
    f = node.fields(("name", "speech", "signal", "level_db", "position", "path"), required=("name",))
    name = f["name"].string()
    if not _NAME.match(name):
        raise f["name"].error(f"{name!r} must be a plain file name (letters, digits, _ . -)")
    if ("speech" in f) == ("signal" in f):
        raise node.error("give either 'speech' (built-in speech) or 'signal' (a sound file), not both or neither")
    speech = _speech(f["speech"]) if "speech" in f else None
    signal = _signal(f["signal"], scene_path) if "signal" in f else None
    level = f["level_db"].number(ge=-120, le=0, unit="dBFS") if "level_db" in f else -30.0
    traj = _trajectory(f, node, array, room, duration)
    return SourceSpec(name, speech, signal, level, traj, str(node.pos or node.file))


def _speech(node: _Node) -> SpeechSpec:
    f = node.fields(("voice", "text", "start", "pause", "rate", "engine"), required=("text",))
    voice = f["voice"].string() if "voice" in f else "en-us+f5"
    if not re.match(r"^[A-Za-z0-9_+\-]+$", voice):
        raise f["voice"].error(f"{voice!r} is not a voice name like en-us+f5")
    t = f["text"]
    sentences = tuple(i.string() for i in t.items()) if isinstance(t.value, list) else (t.string(),)
    if not sentences:
        raise t.error("needs at least one sentence")
    start = f["start"].number(ge=0, unit="s") if "start" in f else 0.5
    pause = f["pause"].number(ge=0, le=60, unit="s") if "pause" in f else 0.8
    rate = f["rate"].integer(ge=80, le=450) if "rate" in f else 150
    engine = f["engine"].string() if "engine" in f else "auto"
    if engine not in ENGINES:
        raise f["engine"].error(f"must be one of {', '.join(ENGINES)}, got {engine!r}")
    return SpeechSpec(voice, sentences, start, pause, rate, engine)


def _signal(node: _Node, scene_path: Path) -> SignalSpec:
    f = {"file": node} if isinstance(node.value, str) else node.fields(
        ("file", "start", "channel", "loop", "text"), required=("file",))
    fname = f["file"].string()
    found = find_data_file(fname, scene_path.parent)
    if found is None or not found.is_file():
        raise f["file"].error(f"sound file {fname!r} not found (relative paths are looked up beside the "
                              f"scene file, then in the working folder)")
    start = f["start"].number(ge=0, unit="s") if "start" in f else 0.0
    channel = f["channel"].integer(ge=0, le=255) if "channel" in f else 0
    loop = f["loop"].boolean() if "loop" in f else False
    text = f["text"].string() if "text" in f else None
    return SignalSpec(found, start, channel, loop, text)


def _noise(node: _Node, array: ArraySpec, room: RoomSpec, duration: float) -> NoiseSpec:
    f = node.fields(("snr_db", "diffuse", "fan", "sensor"), required=("snr_db",))
    snr = f["snr_db"].number(ge=-30, le=100, unit="dB")
    diffuse = _level(f["diffuse"]) if "diffuse" in f else None
    sensor = _level(f["sensor"]) if "sensor" in f else None
    fan = None
    if "fan" in f:
        ff = f["fan"].fields(("level_db", "position", "tones", "cutoff"), required=("position",))
        level = ff["level_db"].number(ge=-100, le=100, unit="dB") if "level_db" in ff else 0.0
        traj = _trajectory({"position": ff["position"]}, f["fan"], array, room, duration)
        tones = DEFAULT_TONES
        if "tones" in ff:
            tones = tuple(_tone(t) for t in ff["tones"].items())
        cutoff = ff["cutoff"].number(gt=20, le=20000, unit="Hz") if "cutoff" in ff else 800.0
        fan = FanSpec(level, traj, tones, cutoff)
    if diffuse is None and fan is None and sensor is None:
        raise node.error("give at least one of 'diffuse', 'fan', 'sensor' (or remove 'noise' for none)")
    return NoiseSpec(snr, diffuse, fan, sensor)


def _level(node: _Node) -> float:
    if node.value is None:
        return 0.0
    f = node.fields(("level_db",))
    return f["level_db"].number(ge=-100, le=100, unit="dB") if "level_db" in f else 0.0


def _tone(node: _Node) -> tuple[float, float]:
    f = node.fields(("freq", "level_db"), required=("freq",))
    freq = f["freq"].number(gt=0, le=20000, unit="Hz")
    level = f["level_db"].number(ge=-100, le=60, unit="dB") if "level_db" in f else 0.0
    return freq, level
