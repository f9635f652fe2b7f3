"""Scene simulator: rooms, arrays, moving speech sources and noise, with ground truth (``flowears simulate``).

Scene format, speech fallback and RT60 calibration: docs/simulate.md.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

from flowears.lazy import lazy_attributes
from flowears.paths import DATA_ROOT
from flowears.sim.scene import Scene, SceneError, load_scene
from flowears.sim.speech import espeak_version

# The generator pulls in pyroomacoustics and scipy.signal: imported on first use.
__getattr__ = lazy_attributes("flowears.sim", {"simulate": "generate", "SimResult": "generate"})

__all__ = ["SimResult", "Scene", "SceneError", "simulate", "load_scene", "demo_input", "demo_scene",
           "cache_dir", "cached_folder", "is_simulated", "simulate_cached"]


def cache_dir() -> Path:
    """``$FLOWEARS_CACHE``, else ``~/.cache/flowears``."""
    env = os.environ.get("FLOWEARS_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "flowears"


def demo_scene() -> Path:
    """The scene of the embedded demo input: ``tests/scenes/static.yaml``."""
    return DATA_ROOT / "tests" / "scenes" / "static.yaml"


# Modules that cache, write or drive scene files but do not render them: a generated scene is hashed by
# its own bytes, so editing these must not throw away every cached simulation.
_NOT_RENDERING = frozenset({"__init__.py", "__main__.py", "cli.py", "sentences.py", "suite.py", "suite_gen.py",
                            "suite_spec.py"})


def _code_version() -> str:
    """A digest of the simulator's rendering sources and of the speech engine it would use."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        if path.name in _NOT_RENDERING:
            continue
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    h.update((espeak_version() or "no-espeak").encode())
    try:
        h.update(metadata.version("pyroomacoustics").encode())
    except metadata.PackageNotFoundError:
        pass
    return h.hexdigest()


def cached_folder(scene_path: str | Path, seed: int | None = None, name: str | None = None) -> Path:
    """The folder :func:`simulate_cached` uses for a scene, whether or not it exists yet.

    ``<cache>/<name>-<digest>/`` (``name`` defaults to the scene file's stem) where the digest covers
    the scene file, the sound files it plays, the seed and the simulator's rendering code
    (:func:`cache_dir` gives ``<cache>``).
    """
    scene_path = Path(scene_path)
    scene = load_scene(scene_path)
    h = hashlib.sha256(scene_path.read_bytes() + b"\0" + _code_version().encode())
    h.update(f"seed={scene.seed if seed is None else seed}".encode())
    for src in scene.sources:
        if src.signal is not None:
            h.update(src.signal.file.read_bytes())
    return cache_dir() / f"{name or scene_path.stem}-{h.hexdigest()[:16]}"


def is_simulated(folder: Path) -> bool:
    """Whether a simulator output folder is complete (its mixture and truth written)."""
    return (folder / "mixture.wav").is_file() and (folder / "truth.json").is_file()


def simulate_cached(scene_path: str | Path, seed: int | None = None, name: str | None = None) -> Path:
    """Simulate a scene once into the cache and reuse the result (for demos and graph regression tests).

    The folder is :func:`cached_folder`'s: ``<cache>/<name>-<digest>/``, the digest covering the scene
    file, the sound files it plays, the seed and the simulator's rendering code.

    Returns
    -------
    pathlib.Path
        The output folder (mixture.wav, truth.json, sources/).
    """
    folder = cached_folder(scene_path, seed, name)
    if is_simulated(folder):
        return folder
    root = folder.parent
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=root))
    try:
        from flowears.sim.generate import simulate

        simulate(scene_path, tmp, seed=seed)
        try:
            tmp.rename(folder)  # atomic: a concurrent first use either wins or finds the folder there
        except OSError:
            if not (folder / "mixture.wav").is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return folder


def demo_input() -> Path:
    """The embedded demo recording: the mixture of ``tests/scenes/static.yaml`` (8 channels, 48 kHz, 10 s).

    Generated on first use into ``<cache>/demo-<digest>/`` (:func:`simulate_cached`; the digest covers
    the scene file and the simulator's code) and reused afterwards.  The folder also holds the
    truth.json and per-source images of that run.

    Returns
    -------
    pathlib.Path
        The ``mixture.wav`` file.
    """
    return simulate_cached(demo_scene(), name="demo") / "mixture.wav"
