"""Suite files (``suites/*.yaml``): the seed, count and ranges a randomized scene suite is drawn from,
checked with errors that name file:line:col and key; and each array's simulation rate.

Format: docs/simulate.md, "Scene suites".  Generation: :mod:`flowears.sim.suite_gen`; the suite on disk
and its index: :mod:`flowears.sim.suite`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from flowears.arrays import MicArray
from flowears.devices import DeviceProfile, list_profiles
from flowears.diagnostics import GraphError, Pos
from flowears.paths import DATA_ROOT, find_data_file
from flowears.sim.scene import SceneError, _Node
from flowears.yamlpos import load_yaml

SUITE_VERSION = 1
SCENARIOS = ("static", "moving", "crossing", "onoff")
NOISE_KINDS = ("diffuse", "directional", "both")
WALL_MARGIN = 0.3  # m: a talker's mouth at least this far from every wall, floor and ceiling

# Arrays that no sound-card profile names as its default array: the card they are wired to
# (hardware/README.md: the IRL-1 robot's array is on the ManyEars 8SoundsUSB card).
ARRAY_CARDS = {"manyears_robot8": "8soundsusb"}


class SuiteError(SceneError):
    """A suite file problem; the message starts with ``file:line:col:`` and names the key."""


@dataclass(frozen=True)
class SuiteSpec:
    """A suite file, checked.  Ranges are ``(low, high)``, inclusive; units as in the file."""

    path: Path
    name: str
    doc: str
    seed: int
    count: int
    duration: tuple[float, float]  # s
    arrays: tuple[str, ...]
    rate: int | None  # Hz where the array's card offers it, else the array's native rate; None: native
    room_size: tuple[float, float]  # m, length and width
    room_height: tuple[float, float]  # m
    rt60: tuple[float, float]  # s, calibrated targets
    snr_db: tuple[float, float]
    noise_kinds: tuple[str, ...]
    talkers: tuple[int, int]
    distance: tuple[float, float]  # m from the microphones' centroid
    elevation: tuple[float, float]  # deg, from the microphones' centroid
    pause: tuple[float, float]  # s between sentences
    speed: tuple[float, float]  # m/s of a walking talker
    scenarios: tuple[str, ...]
    reverberant: float  # s: rt60 target at or above this is labelled 'reverberant'
    many_talkers: int  # this many talkers or more is labelled 'many-talkers'
    text: str = field(repr=False, default="")

    @property
    def seeds(self) -> range:
        """The scenes' seeds: ``seed + i`` for scene ``i``."""
        return range(self.seed, self.seed + self.count)

    def scene_id(self, i: int) -> str:
        return f"{self.name}-{i:03d}"


def _range(node: _Node, *, ge: float, le: float, unit: str, integer: bool = False) -> tuple[Any, Any]:
    items = node.items() if isinstance(node.value, list) else None
    if items is None or len(items) != 2:
        raise node.error(f"needs [low, high] ({unit}), got {node.value!r}")
    lo, hi = ((i.integer(ge=int(ge), le=int(le)) for i in items) if integer
              else (i.number(ge=ge, le=le, unit=unit) for i in items))
    if lo > hi:
        raise node.error(f"low {lo:g} is above high {hi:g}")
    return lo, hi


def _names(node: _Node, allowed: tuple[str, ...]) -> tuple[str, ...]:
    out = tuple(i.string() for i in node.items())
    for i, v in zip(node.items(), out):
        if v not in allowed:
            raise i.error(f"must be one of {', '.join(allowed)}, got {v!r}")
    if not out:
        raise node.error(f"needs at least one of {', '.join(allowed)}")
    return out


def shipped_arrays() -> tuple[str, ...]:
    """Every array file of ``hardware/arrays`` (names, sorted)."""
    folder = find_data_file("hardware/arrays")
    return tuple(sorted(p.stem for p in folder.glob("*.yaml"))) if folder else ()


def suite_path(name: str | Path) -> Path:
    """``dev``, ``test``, ``smoke`` (or any stem in ``suites/``) or a suite file's path."""
    text = str(name)
    if not text.endswith((".yaml", ".yml")) and "/" not in text:
        cand = DATA_ROOT / "suites" / f"{text}.yaml"
        if cand.is_file():
            return cand
        known = sorted(p.stem for p in (DATA_ROOT / "suites").glob("*.yaml"))
        raise SuiteError(f"no suite {text!r}; known suites: {', '.join(known) or 'none'} (or give a suite file)")
    return Path(text)


def load_suite(name: str | Path, count: int | None = None) -> SuiteSpec:
    """Read and check a suite file (``count`` overrides the file's).

    Raises
    ------
    SuiteError
        ``file:line:col: key.path: what is wrong`` for the first problem found.
    """
    path = suite_path(name)
    file = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SuiteError(f"{file}: cannot read the suite file: {exc.strerror}") from None
    try:
        data = load_yaml(text, file)
    except GraphError as exc:
        raise SuiteError(f"{exc.diagnostics[0].pos or file}: {exc.diagnostics[0].message}") from None
    root = _Node(data, getattr(data, "pos", Pos(file, 1, 1)), "", file)
    try:
        return _suite(root, path, text, count)
    except SceneError as exc:
        raise SuiteError(str(exc)) from None


def _suite(root: _Node, path: Path, text: str, count: int | None) -> SuiteSpec:
    top = root.fields(("suite", "name", "doc", "seed", "count", "duration", "arrays", "rate", "room", "noise",
                       "talkers", "classes"), required=("seed", "count", "duration"))
    if "suite" in top and top["suite"].integer() != SUITE_VERSION:
        raise top["suite"].error(f"this flowears reads suite format {SUITE_VERSION}")
    name = top["name"].string() if "name" in top else path.stem
    n = top["count"].integer(ge=1, le=100000) if count is None else int(count)
    if n < 1:
        raise SuiteError(f"{path}: count: must be at least 1, got {n}")
    seed = top["seed"].integer(ge=0, le=2**32 - 1 - n)
    duration = _range(top["duration"], ge=1.0, le=600.0, unit="s")
    shipped = shipped_arrays()
    arrays = shipped
    if "arrays" in top and top["arrays"].value != "all":
        arrays = tuple(i.string() for i in top["arrays"].items())
        for i, a in zip(top["arrays"].items(), arrays):
            if a not in shipped:
                raise i.error(f"no array {a!r} in hardware/arrays (arrays: {', '.join(shipped)})")
    rate = None
    if "rate" in top and top["rate"].value != "native":
        rate = top["rate"].integer(ge=8000, le=192000)
    room = top["room"].fields(("size", "height", "rt60")) if "room" in top else {}
    noise = top["noise"].fields(("snr_db", "kinds")) if "noise" in top else {}
    tk = top["talkers"].fields(("count", "distance", "elevation", "pause", "speed", "scenarios")) \
        if "talkers" in top else {}
    cl = top["classes"].fields(("reverberant", "many_talkers")) if "classes" in top else {}

    def rng_of(f: dict, key: str, default: tuple, **kw: Any) -> tuple:
        return _range(f[key], **kw) if key in f else default

    spec = SuiteSpec(
        path=path, name=name, doc=top["doc"].string() if "doc" in top else "", seed=seed, count=n,
        duration=duration, arrays=arrays, rate=rate,
        room_size=rng_of(room, "size", (3.0, 10.0), ge=2.0, le=50.0, unit="m"),
        room_height=rng_of(room, "height", (2.5, 4.0), ge=2.0, le=20.0, unit="m"),
        rt60=rng_of(room, "rt60", (0.2, 1.2), ge=0.1, le=3.0, unit="s"),
        snr_db=rng_of(noise, "snr_db", (0.0, 30.0), ge=-20.0, le=80.0, unit="dB"),
        noise_kinds=_names(noise["kinds"], NOISE_KINDS) if "kinds" in noise else NOISE_KINDS,
        talkers=rng_of(tk, "count", (1, 4), ge=1, le=8, unit="talkers", integer=True),
        distance=rng_of(tk, "distance", (0.7, 4.0), ge=0.3, le=20.0, unit="m"),
        elevation=rng_of(tk, "elevation", (-20.0, 60.0), ge=-80.0, le=80.0, unit="deg"),
        pause=rng_of(tk, "pause", (0.3, 3.0), ge=0.0, le=30.0, unit="s"),
        speed=rng_of(tk, "speed", (0.3, 1.5), ge=0.05, le=5.0, unit="m/s"),
        scenarios=_names(tk["scenarios"], SCENARIOS) if "scenarios" in tk else SCENARIOS,
        reverberant=cl["reverberant"].number(gt=0, unit="s") if "reverberant" in cl else 0.7,
        many_talkers=cl["many_talkers"].integer(ge=2, le=8) if "many_talkers" in cl else 3,
        text=text)
    if "crossing" in spec.scenarios and spec.talkers[1] < 2:
        raise tk["count"].error("the 'crossing' scenario needs up to 2 talkers or more")
    if spec.room_size[0] < 2 * (WALL_MARGIN + spec.distance[0]) / 1.5:
        raise room["size"].error(f"rooms of {spec.room_size[0]:g} m leave no room for talkers "
                                 f"{spec.distance[0]:g} m away")
    for a in arrays:
        array_rate(a, rate)  # every array has a rate, before anything is generated
    return spec


@lru_cache(maxsize=1)
def _profiles() -> tuple[DeviceProfile, ...]:
    return tuple(list_profiles())


@lru_cache(maxsize=64)
def array_positions(array: str) -> np.ndarray:
    """``(M, 3)`` microphone positions (m, array frame) of a ``hardware/arrays`` file."""
    return MicArray.from_param(array, resolve=find_data_file).positions


def array_rate(array: str, wanted: int | None = None) -> int:
    """The sample rate (Hz) an array is simulated at: its card's default rate (the native rate), or
    ``wanted`` where the card lists it among its rates.

    The card is the ``hardware/devices`` profile whose ``input.array`` is this array, else the one in
    :data:`ARRAY_CARDS`.

    Raises
    ------
    SuiteError
        No profile names the array, or the profiles that do disagree on its default rate.
    """
    profiles = [p for p in _profiles() if p.input.array == array]
    if not profiles and array in ARRAY_CARDS:
        profiles = [p for p in _profiles() if p.name == ARRAY_CARDS[array]]
    natives = {int(p.input.rate) for p in profiles if p.input.rate}
    if len(natives) != 1:
        why = (f"its cards disagree on the default rate ({sorted(natives)})" if natives
               else "no sound-card profile in hardware/devices names it")
        raise SuiteError(f"array {array!r}: {why}; name its card in flowears.sim.suite.ARRAY_CARDS")
    native = natives.pop()
    offered = {int(r) for p in profiles for r in p.input.rates} | {native}
    return int(wanted) if wanted is not None and wanted in offered else native


