"""Randomized scene suites on disk: ``flowears simulate --suite NAME -o DIR``.

A suite file (:mod:`flowears.sim.suite_spec`) gives a base seed, a scene count and the ranges scenes are
drawn from.  Scene ``i`` is a function of the ranges, ``i`` (which picks its array and scenario, cycled
so that every array and every scenario appears) and its seed ``seed + i`` alone
(:func:`flowears.sim.suite_gen.generate_scene`), so a longer suite keeps the scenes of a shorter one and
splits with disjoint seed ranges share no scene.  Each scene is written as an ordinary scene file,
simulated through :func:`flowears.sim.simulate_cached`, and listed in the index ``DIR/suite.json``
(format: docs/simulate.md, "Scene suites").
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flowears.sim.scene import SceneError
from flowears.sim.suite_gen import GeneratedScene, generate_scene, scene_yaml
from flowears.sim.suite_spec import SUITE_VERSION, SuiteError, SuiteSpec, load_suite

__all__ = ["INDEX_FILE", "SuiteError", "SuiteSpec", "load_suite", "generate_scene", "scene_yaml",
           "write_scenes", "run_suite", "load_index"]

INDEX_FILE = "suite.json"


def write_scenes(spec: SuiteSpec, out_dir: str | Path) -> list[tuple[GeneratedScene, Path]]:
    """Generate every scene of a suite and write ``out_dir/<id>/scene.yaml`` (nothing simulated)."""
    out = Path(out_dir)
    written = []
    for i in range(spec.count):
        g = generate_scene(spec, i)
        folder = out / g.id
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "scene.yaml"
        text = scene_yaml(g, spec)
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)
        written.append((g, path))
    return written


def _simulate_one(scene_file: str, scene_id: str) -> tuple[str, float, bool, str | None]:
    """Simulate (or find in the cache) one scene: (cache folder, seconds, was cached, error)."""
    from flowears.sim import cached_folder, is_simulated, simulate_cached

    t0 = time.perf_counter()
    try:
        cached = is_simulated(cached_folder(scene_file, name=scene_id))
        folder = simulate_cached(scene_file, name=scene_id)
    except (SceneError, OSError, ValueError) as exc:
        return "", time.perf_counter() - t0, False, f"{type(exc).__name__}: {exc}"
    return str(folder), time.perf_counter() - t0, cached, None


def _link_outputs(src: Path, dst: Path) -> None:
    """Put the simulator's files of ``src`` (a cache folder) into ``dst``: hard links, else copies."""
    for name in ("mixture.wav", "mixture.raw", "truth.json"):
        (dst / name).unlink(missing_ok=True)
    shutil.rmtree(dst / "sources", ignore_errors=True)
    for f in sorted(src.rglob("*")):
        if f.is_dir():
            continue
        target = dst / f.relative_to(src)
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(f, target)
        except OSError:
            shutil.copy2(f, target)


def run_suite(spec: SuiteSpec, out_dir: str | Path, jobs: int = 1, simulate: bool = True,
              log: Callable[[str], None] | None = None) -> Path:
    """Generate a suite's scene files into ``out_dir``, simulate them (cached) and write its index.

    Parameters
    ----------
    spec : SuiteSpec
        From :func:`load_suite`.
    out_dir : str or pathlib.Path
        Gets ``<id>/scene.yaml`` and, simulated, what ``flowears simulate`` writes (mixture.wav,
        truth.json, sources/) in each ``<id>/``; a copy of the suite file as ``suite.yaml``; the index
        ``suite.json``.
    jobs : int
        Scenes simulated at once (processes).
    simulate : bool
        False: scene files and index only (every scene's ``status`` is ``"generated"``).
    log : callable, optional
        One line per scene.

    Returns
    -------
    pathlib.Path
        The index file.
    """
    say = log or (lambda _msg: None)
    out = Path(out_dir)
    _check_folder(out, spec)
    out.mkdir(parents=True, exist_ok=True)
    scenes = write_scenes(spec, out)
    (out / "suite.yaml").write_text(spec.text)
    if simulate:  # an index from the start: an interrupted run leaves a folder that a rerun accepts
        _write_index(out, spec, [{**_row(g), "status": "generated"} for g, _ in scenes])
    results: dict[str, tuple[str, float, bool, str | None]] = {}
    if simulate:
        todo = [(str(path), g.id) for g, path in scenes]
        if jobs > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futures = {sid: pool.submit(_simulate_one, f, sid) for f, sid in todo}
                for sid, fut in futures.items():
                    results[sid] = fut.result()
                    _report(say, sid, results[sid], len(results), len(todo))
        else:
            for f, sid in todo:
                results[sid] = _simulate_one(f, sid)
                _report(say, sid, results[sid], len(results), len(todo))
    entries = []
    for g, _ in scenes:
        e = _row(g)
        if simulate:
            folder, _, _, error = results[g.id]
            if error is None:
                _link_outputs(Path(folder), out / g.id)
                e.update({"status": "ok", "truth": f"{g.id}/truth.json", "mixture": f"{g.id}/mixture.wav"})
            else:
                e.update({"status": "error", "error": error})
        else:
            e["status"] = "generated"
        entries.append(e)
    return _write_index(out, spec, entries)


def _row(g: GeneratedScene) -> dict[str, Any]:
    return {"id": g.id, "folder": g.id, "scene": f"{g.id}/scene.yaml", **g.entry()}


def _check_folder(out: Path, spec: SuiteSpec) -> None:
    """Refuse a folder that holds something other than this suite (its files would be mixed in)."""
    if not out.exists():
        return
    if not out.is_dir():
        raise SuiteError(f"{out}: not a folder")
    if (out / INDEX_FILE).is_file():
        try:
            name = json.loads((out / INDEX_FILE).read_text()).get("name")
        except (ValueError, AttributeError):
            name = None
        if name != spec.name:
            raise SuiteError(f"{out}: holds suite {name!r}, not {spec.name!r}; give another folder")
    elif any(out.iterdir()):
        raise SuiteError(f"{out}: holds files that are not a suite's; give an empty or new folder")


def _write_index(out: Path, spec: SuiteSpec, entries: list[dict[str, Any]]) -> Path:
    index = {"suite": SUITE_VERSION, "name": spec.name, "doc": spec.doc, "suite_file": "suite.yaml",
             "suite_digest": hashlib.sha256(spec.text.encode()).hexdigest()[:16], "seed": spec.seed,
             "count": spec.count, "scenes": entries}
    tmp = out / f".{INDEX_FILE}.tmp"
    tmp.write_text(dumps_index(index))
    tmp.replace(out / INDEX_FILE)  # atomic: a reader sees the old index or the whole new one
    return out / INDEX_FILE


def dumps_index(index: dict[str, Any]) -> str:
    """The index as JSON: one key a line, and one line per scene (diffs and ``grep`` stay readable)."""
    head = {k: v for k, v in index.items() if k != "scenes"}
    lines = [f" {json.dumps(k)}: {json.dumps(v)}," for k, v in head.items()]
    rows = ",\n".join(f"  {json.dumps(e)}" for e in index["scenes"])
    return "{\n" + "\n".join(lines) + '\n "scenes": [\n' + rows + "\n ]\n}\n"


def _report(say: Callable[[str], None], sid: str, res: tuple[str, float, bool, str | None], k: int,
            n: int) -> None:
    _, seconds, cached, error = res
    what = f"error: {error}" if error else ("cached" if cached else f"simulated in {seconds:.1f} s")
    say(f"[{k}/{n}] {sid}: {what}")


def load_index(path: str | Path) -> dict[str, Any]:
    """A suite index (``suite.json``, or the folder holding it), its paths made absolute."""
    path = Path(path)
    if path.is_dir():
        path = path / INDEX_FILE
    data = json.loads(path.read_text())
    for e in data["scenes"]:
        for key in ("folder", "scene", "truth", "mixture"):
            if key in e:
                e[key] = str(path.parent / e[key])
    return data
