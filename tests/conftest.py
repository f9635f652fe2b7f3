"""Shared fixtures: small deterministic recordings written on demand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

ROOT = Path(__file__).resolve().parent.parent


def write_noise(path: Path, seconds: float, channels: int = 8, rate: int = 48000, seed: int = 0) -> np.ndarray:
    """Write a float32 WAV of band-limited random noise; return its samples ``(n, channels)``."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((int(seconds * rate), channels)).astype(np.float32) * 0.1
    sf.write(str(path), x, rate, subtype="FLOAT")
    return x


def slow_block_source(seconds_per_frame: float) -> str:
    """Python source of a custom block ``Slow`` that passes samples through, sleeping per frame (for a run
    slow enough to interrupt in the middle)."""
    return f'''
import time
from flowears import Block, In, Out
from flowears.ports import Samples


class Slow(Block):
    """Passes samples through, slowly ({seconds_per_frame:g} s a frame)."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))

    def process(self, samples):
        time.sleep({seconds_per_frame!r} * samples.shape[0])
        return {{"out": samples}}
'''


@pytest.fixture
def noise_wav(tmp_path: Path) -> tuple[Path, np.ndarray]:
    path = tmp_path / "noise8.wav"
    return path, write_noise(path, 1.3)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run tests/batch last.

    Its Dask clusters leave threads in the test process (the client's event loop, the offload pool), and
    the scheduler then refuses to fork pipeline stages (forking a process that runs other threads can
    leave the child on a held lock): the tests of staged runs must come before them.
    """
    items.sort(key=lambda item: item.nodeid.replace("\\", "/").startswith("tests/batch/"))
