"""espeak-ng's version is asked once per installed binary and kept in the cache folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from flowears.sim import speech


def _fake_espeak(folder: Path, version: str) -> Path:
    """An ``espeak-ng`` that prints ``version`` and counts its calls in ``calls.txt`` beside it."""
    exe = folder / "espeak-ng"
    exe.write_text(f"#!/bin/sh\necho x >> '{folder}/calls.txt'\n"
                   f"echo 'eSpeak NG text-to-speech: {version}  Data at: /nowhere'\n")
    exe.chmod(0o755)
    return exe


def _calls(folder: Path) -> int:
    f = folder / "calls.txt"
    return len(f.read_text().splitlines()) if f.exists() else 0


@pytest.fixture
def fresh(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    monkeypatch.setenv("PATH", str(bin_dir))
    monkeypatch.setenv("FLOWEARS_CACHE", str(tmp_path / "cache"))
    speech.espeak_version.cache_clear()
    yield bin_dir
    speech.espeak_version.cache_clear()


def test_the_version_is_asked_once_then_read_from_the_cache(fresh: Path) -> None:
    _fake_espeak(fresh, "1.51")
    assert speech.espeak_version().strip() == "eSpeak NG text-to-speech: 1.51"
    speech.espeak_version.cache_clear()        # a new process
    assert speech.espeak_version().strip() == "eSpeak NG text-to-speech: 1.51"
    assert _calls(fresh) == 1


def test_a_new_binary_is_asked_again(fresh: Path) -> None:
    exe = _fake_espeak(fresh, "1.51")
    assert speech.espeak_version().strip().endswith("1.51")
    _fake_espeak(fresh, "1.52.1")               # an upgrade: another size
    st = exe.stat()
    os.utime(exe, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    speech.espeak_version.cache_clear()
    assert speech.espeak_version().strip().endswith("1.52.1")
    assert _calls(fresh) == 2


def test_a_corrupt_record_is_replaced(fresh: Path, tmp_path: Path) -> None:
    _fake_espeak(fresh, "1.51")
    record = tmp_path / "cache" / "espeak-version.json"
    record.parent.mkdir(parents=True)
    record.write_text("{not json")
    assert speech.espeak_version().strip().endswith("1.51")
    assert '"version"' in record.read_text()


def test_no_espeak_is_none(fresh: Path) -> None:
    assert speech.espeak_version() is None
