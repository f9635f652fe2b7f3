"""Scene generation for suites: one scene from a suite's ranges and a seed, and its scene file's text.

Talkers are placed and moved in room coordinates, and every range (distance, elevation, speed) is
checked along their whole path as seen from the microphones' centroid (truth's direction origin).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flowears.sim.geometry import ArrayPose, Trajectory, Waypoint, rotation_matrix, vector_to_spherical
from flowears.sim.sentences import HARVARD, VOICES
from flowears.sim.suite_spec import WALL_MARGIN, SuiteError, SuiteSpec, array_positions, array_rate

# Fixed choices (not ranges of the suite file), documented in docs/simulate.md:
MIN_SEPARATION = 20.0  # deg between talkers at all times, except the two of a crossing
LEVEL_DB = (-36.0, -26.0)  # dBFS, each talker's level at the reference microphone
SPEECH_RATE = (135, 165)  # words per minute
SENSOR_DB = -30.0  # microphone self-noise, relative to the other noise components
ONOFF_PAUSE = 1.5  # s: the shortest pause of an on/off talker
SLACK = {"distance": 0.01, "elevation": 0.1, "speed": 0.01}  # kept inside the ranges against rounding
# The longest RT60 a room can be calibrated to: its responses end at the image-source order cap (90), and
# T30 measured at 1 % absorption was 0.21 s per metre of the mean dimension (0.84 s in 4.8 x 4.3 x 3.0 m,
# dev scene 27 before this bound); 10 % below that.  Longer targets get a larger room.
RT60_PER_METRE = 0.19


@dataclass
class Talker:
    """One generated talker: its waypoints (room, m; times s) and its speech."""

    name: str
    waypoints: list[tuple[float, tuple[float, float, float]]]
    voice: str
    sentences: list[str]
    start: float
    pause: float
    rate: int
    level_db: float

    @property
    def moving(self) -> bool:
        return len({p for _, p in self.waypoints}) > 1

    def trajectory(self) -> Trajectory:
        return Trajectory(tuple(Waypoint(t, "room", p) for t, p in self.waypoints))


@dataclass
class GeneratedScene:
    """One scene of a suite, before it is written: everything the scene file says, and its labels."""

    id: str
    index: int
    seed: int
    scenario: str
    array: str
    sample_rate: int
    duration: float
    room: tuple[float, float, float]
    rt60: float
    array_position: tuple[float, float, float]
    yaw: float
    talkers: list[Talker]
    snr_db: float
    noise_kind: str
    diffuse_db: float | None
    fan: dict[str, Any] | None
    classes: list[str]

    def entry(self) -> dict[str, Any]:
        """The scene's row of the suite index (without the paths)."""
        return {"id": self.id, "index": self.index, "seed": self.seed, "scenario": self.scenario,
                "classes": list(self.classes), "array": self.array, "sample_rate": self.sample_rate,
                "duration": self.duration, "talkers": len(self.talkers),
                "moving_talkers": sum(t.moving for t in self.talkers), "room": list(self.room),
                "rt60": self.rt60, "snr_db": self.snr_db, "noise": self.noise_kind}


def _r(x: float, nd: int) -> float:
    return float(round(float(x), nd))


def _u(rng: np.random.Generator, lo: float, hi: float, nd: int) -> float:
    return _r(rng.uniform(lo, hi), nd)


class _Place:
    """The room and the array's pose: where talkers may be, seen from the microphones' centroid."""

    def __init__(self, spec: SuiteSpec, room: tuple[float, float, float], yaw: float, origin: np.ndarray,
                 mics: np.ndarray) -> None:
        self.room, self.yaw = np.asarray(room), yaw
        self.pose = ArrayPose(origin, rotation_matrix(yaw, 0.0, 0.0))
        self.centroid = self.pose.to_room(mics.mean(axis=0))  # truth's direction origin
        self.lo = {k: getattr(spec, k)[0] + s for k, s in SLACK.items()}
        self.hi = {k: getattr(spec, k)[1] - s for k, s in SLACK.items()}

    def spherical(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Azimuth, elevation (deg, array frame) and distance (m) of room points ``(K, 3)`` from the centroid."""
        _, az, el, d = vector_to_spherical((np.atleast_2d(p) - self.centroid) @ self.pose.rotation)
        return az, el, d

    def ok(self, pts: np.ndarray) -> bool:
        """Room points ``(K, 3)`` all inside the walls' margin and within the distance and elevation ranges."""
        pts = np.atleast_2d(pts)
        if np.any(pts < WALL_MARGIN) or np.any(pts > self.room - WALL_MARGIN):
            return False
        _, el, d = self.spherical(pts)
        return bool(np.all((d >= self.lo["distance"]) & (d <= self.hi["distance"])
                           & (el >= self.lo["elevation"]) & (el <= self.hi["elevation"])))

    def point(self, rng: np.random.Generator, az: float | None = None) -> np.ndarray | None:
        """A random talker position (room, mm), or None when the draw falls outside."""
        az = rng.uniform(-180, 180) if az is None else az
        el = rng.uniform(self.lo["elevation"], self.hi["elevation"])
        d = rng.uniform(self.lo["distance"], self.hi["distance"])
        v = np.array([math.cos(math.radians(el)) * math.cos(math.radians(az)),
                      math.cos(math.radians(el)) * math.sin(math.radians(az)), math.sin(math.radians(el))])
        p = np.round(self.centroid + self.pose.rotation @ (d * v), 3)
        return p if self.ok(p) else None


def path_points(waypoints: list[tuple[float, tuple[float, float, float]]], centroid: np.ndarray,
                step: float = 0.05) -> np.ndarray:
    """Room points ``(K, 3)`` along a talker's straight legs: every ``step`` m, and each leg's points
    nearest the centroid in 3-D and horizontally (where distance and elevation are extreme)."""
    pts = [np.asarray(waypoints[0][1], dtype=np.float64)]
    for (_, a), (_, b) in zip(waypoints, waypoints[1:]):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        seg = b - a
        length = float(np.linalg.norm(seg))
        if length == 0:
            continue
        s = list(np.linspace(0.0, 1.0, max(2, int(math.ceil(length / step)) + 1)))
        for dims in (slice(0, 3), slice(0, 2)):
            den = float(seg[dims] @ seg[dims])
            if den > 0:
                s.append(float(np.clip((centroid[dims] - a[dims]) @ seg[dims] / den, 0.0, 1.0)))
        pts.extend(a + np.asarray(s)[:, None] * seg)
    return np.stack(pts)


def leg_speeds(waypoints: list[tuple[float, tuple[float, float, float]]]) -> list[float]:
    """Speed (m/s) of each leg of a path that moves (legs that stand still are left out)."""
    out = []
    for (ta, a), (tb, b) in zip(waypoints, waypoints[1:]):
        length = float(np.linalg.norm(np.subtract(b, a)))
        if length > 0:
            out.append(length / (tb - ta))
    return out


def _separated(place: _Place, new: Talker, others: list[Talker], duration: float) -> bool:
    ts = np.arange(0.0, duration + 1e-9, 0.1)
    u = _units(place, new, ts)
    return all(np.degrees(np.arccos(np.clip(np.sum(u * _units(place, o, ts), axis=1), -1, 1))).min()
               >= MIN_SEPARATION for o in others)


def _units(place: _Place, t: Talker, ts: np.ndarray) -> np.ndarray:
    v = t.trajectory().room_positions(ts, place.pose) - place.centroid
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _sentences(rng: np.random.Generator, pool: list[str], start: float, pause: float, rate: int,
               duration: float) -> list[str]:
    """Sentences from ``pool`` (taken out of it) for one talker: as many as an estimate of their length
    says fit after ``start``, and one more (which is left out with a warning if it does not fit)."""
    def length(s: str, margin: float = 1.0) -> float:
        # s: espeak-ng took 0.80 to 0.93 x (words x 60 / rate) for the Harvard sentences at 135-165 wpm
        return len(s.split()) * 60.0 / rate * 0.95 * margin

    # the first sentence must fit (a scene whose first sentence does not fit is an error): 20 % to spare
    fits = [s for s in pool if start + length(s, 1.2) <= duration]
    if not fits:
        fits = [min(pool, key=length)]
    first = fits[int(rng.integers(len(fits)))]
    out = [first]
    pool.remove(first)
    t = start + length(first)
    while pool and t < duration:
        s = pool.pop(int(rng.integers(len(pool))))
        out.append(s)
        t += pause + length(s)
    return out


def generate_scene(spec: SuiteSpec, i: int) -> GeneratedScene:
    """Scene ``i`` of a suite (0-based), from ``spec.seed + i``.

    Its array is ``spec.arrays[i % len]`` and its scenario ``spec.scenarios[i % len]``: both cycle, so a
    suite with at least ``len(arrays) * len(scenarios)`` scenes (and coprime counts) has every pair.
    """
    seed = spec.seed + i
    rng = np.random.default_rng(seed)
    array = spec.arrays[i % len(spec.arrays)]
    scenario = spec.scenarios[i % len(spec.scenarios)]
    rate = array_rate(array, spec.rate)
    duration = _u(rng, *spec.duration, 1)
    rt60 = _u(rng, *spec.rt60, 2)
    for _ in range(1000):  # a room in which the image-source model reaches that RT60
        length, width = (_u(rng, *spec.room_size, 2) for _ in range(2))
        room = (length, width, _u(rng, *spec.room_height, 2))
        if rt60 <= RT60_PER_METRE * sum(room) / 3:
            break
    else:
        raise SuiteError(f"{spec.path}: scene {i}: an RT60 of {rt60:g} s needs rooms larger than the suite's "
                         f"(about {rt60 / RT60_PER_METRE:.1f} m on average)")
    mics = array_positions(array)
    lo_n, hi_n = spec.talkers
    n_talkers = int(rng.integers(max(lo_n, 2 if scenario == "crossing" else 1), hi_n + 1))

    for _ in range(200):  # an array pose that leaves room for the talkers
        place = _array_place(spec, rng, room, mics)
        talkers = _talkers(spec, rng, place, scenario, n_talkers, duration)
        if talkers is not None:
            break
    else:
        raise SuiteError(f"{spec.path}: scene {i}: no talker layout found in a {room} m room "
                         f"(the ranges leave too little space)")

    kind = spec.noise_kinds[int(rng.integers(len(spec.noise_kinds)))]
    snr = _u(rng, *spec.snr_db, 1)
    diffuse_db = None if kind == "directional" else (0.0 if kind == "diffuse" else _u(rng, -6.0, 0.0, 1))
    fan = None
    if kind != "diffuse":
        for _ in range(1000):
            p = np.round([rng.uniform(0.2, d - 0.2) for d in room], 3)
            if np.linalg.norm(p - place.centroid) >= 1.0:
                break
        f0 = _u(rng, 90.0, 150.0, 1)
        fan = {"position": tuple(float(v) for v in p), "cutoff": float(int(rng.uniform(400, 1500))),
               "tones": [(f0, 3.0), (_r(2 * f0, 1), -3.0), (_r(3 * f0, 1), -8.0)]}

    classes = ["moving" if any(t.moving for t in talkers) else "static"]
    if scenario in ("crossing", "onoff"):
        classes.append(scenario)
    if len(talkers) >= spec.many_talkers:
        classes.append("many-talkers")
    if rt60 >= spec.reverberant:
        classes.append("reverberant")
    classes.append(array)
    return GeneratedScene(spec.scene_id(i), i, seed, scenario, array, rate, duration, room, rt60,
                          tuple(float(v) for v in place.pose.center), place.yaw, talkers, snr, kind, diffuse_db,
                          fan, classes)


def _array_place(spec: SuiteSpec, rng: np.random.Generator, room: tuple[float, float, float],
                 mics: np.ndarray) -> _Place:
    """A random yaw and position: microphones at least 0.5 m from the walls, centroid 0.6 to 1.6 m high."""
    yaw = _u(rng, -180.0, 180.0, 1)
    rot = rotation_matrix(yaw, 0.0, 0.0)
    rel = mics @ rot.T
    ext = rel - rel.mean(axis=0)
    lo = 0.5 - ext.min(axis=0)
    hi = np.asarray(room) - 0.5 - ext.max(axis=0)
    lo[2], hi[2] = max(0.6, 0.1 - ext[:, 2].min()), min(1.6, room[2] - 0.3 - ext[:, 2].max())
    centroid = np.array([rng.uniform(a, max(a, b)) for a, b in zip(lo, hi)])
    origin = np.round(centroid - rel.mean(axis=0), 3)
    return _Place(spec, room, yaw, origin, mics)


def _talkers(spec: SuiteSpec, rng: np.random.Generator, place: _Place, scenario: str, n: int,
             duration: float) -> list[Talker] | None:
    """The talkers of one scene, or None when they do not fit around this array pose."""
    pool = list(HARVARD)
    voices = [VOICES[k % len(VOICES)] for k in rng.permutation(max(n, len(VOICES)))][:n]
    talkers: list[Talker] = []
    walkers = 0
    if scenario == "crossing":
        pair = _crossing(spec, rng, place, duration)
        if pair is None:
            return None
        talkers.extend(pair)
    while len(talkers) < n:
        k = len(talkers)
        walk = scenario == "moving" and (walkers == 0 or rng.random() < 0.5) or \
            scenario == "crossing" and rng.random() < 0.3
        for _ in range(100):
            wps = _walk(spec, rng, place, duration) if walk else _still(rng, place)
            if wps is None:
                continue
            t = Talker(f"s{k + 1}", wps, "", [], 0.0, 0.0, 0, 0.0)
            if _separated(place, t, talkers, duration):
                talkers.append(t)
                walkers += walk
                break
        else:
            return None
    for t, voice in zip(talkers, voices):
        t.voice = voice
        t.rate = int(rng.integers(SPEECH_RATE[0], SPEECH_RATE[1] + 1))
        t.level_db = _u(rng, *LEVEL_DB, 1)
        if scenario == "onoff":  # comes and goes: starts late, long pauses
            t.start = _u(rng, 1.0, max(1.0, min(0.5 * duration, duration - 4.0)), 2)
            t.pause = _u(rng, max(ONOFF_PAUSE, spec.pause[0]), max(ONOFF_PAUSE, spec.pause[1]), 2)
        else:
            t.start = _u(rng, 0.1, 1.0, 2)
            t.pause = _u(rng, *spec.pause, 2)
        t.sentences = _sentences(rng, pool, t.start, t.pause, t.rate, duration)
    return talkers


def _still(rng: np.random.Generator, place: _Place) -> list | None:
    p = place.point(rng)
    return None if p is None else [(0.0, tuple(float(v) for v in p))]


def _walk(spec: SuiteSpec, rng: np.random.Generator, place: _Place, duration: float) -> list | None:
    """One or two straight legs at one speed (a stop of up to 0.8 s between), mouth height constant."""
    p0 = place.point(rng)
    if p0 is None:
        return None
    t0 = _u(rng, 0.0, 0.35 * duration, 2)
    v = rng.uniform(place.lo["speed"], place.hi["speed"])
    legs = int(rng.integers(1, 3))
    stop = _u(rng, 0.0, 0.8, 2) if legs == 2 else 0.0
    walk_time = rng.uniform(0.3, 1.0) * (duration - t0 - stop - 0.1)
    if walk_time < 0.5:
        return None
    wps = [(t0, tuple(float(x) for x in p0))]
    t, p = t0, p0
    for leg in range(legs):
        heading = rng.uniform(0, 2 * math.pi)
        dt = walk_time / legs
        q = np.round(p + v * dt * np.array([math.cos(heading), math.sin(heading), 0.0]), 3)
        if leg:
            t = _r(t + stop, 2)
            if stop > 0:
                wps.append((t, wps[-1][1]))
        t_end = _r(t + float(np.linalg.norm(q - p)) / v, 3)
        if t_end <= t:
            return None
        wps.append((t_end, tuple(float(x) for x in q)))
        t, p = t_end, q
    return wps if _path_ok(place, wps) else None


def _path_ok(place: _Place, wps: list) -> bool:
    speeds = leg_speeds(wps)
    return (place.ok(path_points(wps, place.centroid))
            and all(place.lo["speed"] <= s <= place.hi["speed"] for s in speeds))


def _crossing(spec: SuiteSpec, rng: np.random.Generator, place: _Place, duration: float) -> list | None:
    """Two talkers who walk past each other in azimuth: at ``t_c`` both are at azimuth ``az_c``, one
    nearer than the other (0.4 m or more apart), walking in opposite directions along straight chords
    whose nearest points to the array are at ``az_c``."""
    t_c = rng.uniform(0.35, 0.65) * duration
    t_max = 2 * min(t_c, duration - t_c) - 0.2
    for _ in range(100):
        az_c = rng.uniform(-180, 180)
        mids = [place.point(rng, az=az_c) for _ in range(2)]
        if any(m is None for m in mids):
            continue
        rho = [float(np.hypot(*(m - place.centroid)[:2])) for m in mids]
        if abs(rho[0] - rho[1]) < 0.4:
            continue
        talkers = []
        for k, (m, r) in enumerate(zip(mids, rho)):
            v = rng.uniform(place.lo["speed"], place.hi["speed"])
            tan_max = v * t_max / (2 * r)
            if math.degrees(math.atan(tan_max)) < 15.0:
                break
            half = math.radians(rng.uniform(15.0, min(70.0, math.degrees(math.atan(tan_max)))))
            # the chord through m, perpendicular to the horizontal line of sight (array frame +az_c + 90 deg)
            side = place.pose.rotation @ np.array([-math.sin(math.radians(az_c)), math.cos(math.radians(az_c)), 0])
            sign = 1.0 if k == 0 else -1.0
            a = np.round(m + sign * r * math.tan(half) * side, 3)
            b = np.round(m - sign * r * math.tan(half) * side, 3)
            walk = float(np.linalg.norm(b - a)) / v
            t0, t1 = _r(t_c - walk / 2, 3), _r(t_c + walk / 2, 3)
            wps = [(t0, tuple(float(x) for x in a)), (t1, tuple(float(x) for x in b))]
            if t0 < 0.05 or t1 > duration - 0.05 or not _path_ok(place, wps):
                break
            talkers.append(Talker(f"s{k + 1}", wps, "", [], 0.0, 0.0, 0, 0.0))
        if len(talkers) == 2:
            return talkers
    return None


# --------------------------------------------------------------------------------------------- scene file


def _num(x: float) -> str:
    s = f"{x:.3f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def _vec(p: tuple[float, ...]) -> str:
    return "[" + ", ".join(_num(v) for v in p) + "]"


def _quote(s: str) -> str:
    return json.dumps(s)  # a JSON string is a YAML scalar


def scene_yaml(g: GeneratedScene, spec: SuiteSpec) -> str:
    """The scene file of a generated scene (format: docs/simulate.md), deterministic to the byte."""
    doc = f"{g.scenario}, {len(g.talkers)} talker(s), {g.array}, RT60 {g.rt60:g} s, SNR {g.snr_db:g} dB"
    lines = [
        f"# Scene {g.index} of suite {spec.name!r} ({spec.path.name}), seed {g.seed}: generated by",
        "# flowears.sim.suite; regenerate it rather than editing it.",
        "scene: 1",
        f"name: {g.id}",
        f"doc: {_quote(doc)}",
        f"labels: [{', '.join(g.classes)}]",
        f"sample_rate: {g.sample_rate}",
        f"duration: {_num(g.duration)}",
        f"seed: {g.seed}",
        "room:",
        f"  dimensions: {_vec(g.room)}",
        f"  rt60: {_num(g.rt60)}",
        "array:",
        f"  file: {g.array}",
        f"  position: {_vec(g.array_position)}",
        f"  orientation: {{yaw: {_num(g.yaw)}}}",
        "sources:",
    ]
    place_centroid = _centroid(g)
    for t in g.talkers:
        lines += [f"  - name: {t.name}",
                  "    speech:",
                  f"      voice: {t.voice}",
                  "      text:"]
        lines += [f"        - {_quote(s)}" for s in t.sentences]
        lines += [f"      start: {_num(t.start)}",
                  f"      pause: {_num(t.pause)}",
                  f"      rate: {t.rate}",
                  f"    level_db: {_num(t.level_db)}"]
        if t.moving:
            lines.append("    path:                    # room coordinates (m); speed " +
                         ", ".join(f"{s:.2f}" for s in leg_speeds(t.waypoints)) + " m/s")
            lines += [f"      - {{t: {_num(tt)}, xyz: {_vec(p)}}}" for tt, p in t.waypoints]
        else:
            _, az, el, d = vector_to_spherical(
                (np.asarray(t.waypoints[0][1]) - place_centroid) @ rotation_matrix(g.yaw, 0, 0))
            lines.append(f"    position: {_vec(t.waypoints[0][1])}   # azimuth {float(az):.1f}, elevation "
                         f"{float(el):.1f} deg, {float(d):.2f} m from the microphones' centroid")
    lines += ["noise:", f"  snr_db: {_num(g.snr_db)}"]
    if g.diffuse_db is not None:
        lines.append(f"  diffuse: {{level_db: {_num(g.diffuse_db)}}}")
    if g.fan is not None:
        tones = ", ".join(f"{{freq: {_num(f)}, level_db: {_num(lv)}}}" for f, lv in g.fan["tones"])
        lines += ["  fan:", f"    position: {_vec(g.fan['position'])}", f"    cutoff: {_num(g.fan['cutoff'])}",
                  f"    tones: [{tones}]"]
    lines.append(f"  sensor: {{level_db: {_num(SENSOR_DB)}}}")
    return "\n".join(lines) + "\n"


def _centroid(g: GeneratedScene) -> np.ndarray:
    mics = array_positions(g.array)
    return ArrayPose(np.asarray(g.array_position), rotation_matrix(g.yaw, 0, 0)).to_room(mics.mean(axis=0))


