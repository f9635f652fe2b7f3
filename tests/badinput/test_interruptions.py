"""Runs stopped by a signal: every output readable, run.json strict and honest, no process left behind.

Each case runs the real command in a subprocess on a slow pipeline (a sleeping block between the source
and the sinks), waits until output is flowing, sends the signal, and reads what is left on disk.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import soundfile as sf

from tests.conftest import slow_block_source, write_noise

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
RATE = 16000

SLOW = slow_block_source(0.003)  # about 2.5 times real time at 16 kHz and hop 128

GRAPH = """\
flowears: 1
blocks:
  src:  {type: io.FileSource, path: long.wav, hop: 128}
  slow: {type: ./slow.py:Slow}
  one:  {type: dsp.SelectChannels, channels: [0]}
  wav:  {type: io.WavSink, path: out.wav, subtype: PCM_16}
  log:  {type: io.JsonlSink, path: frames.jsonl}
connect:
  - src -> slow -> one -> wav
  - one -> log
"""


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A folder with a 60 s two-channel recording, the slow block and the graph (made once)."""
    path = tmp_path_factory.mktemp("interrupt")
    write_noise(path / "long.wav", 60.0, channels=2, rate=RATE)
    (path / "slow.py").write_text(SLOW)
    (path / "g.yaml").write_text(GRAPH)
    return path


def children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    found, frontier = set(), {pid}
    while frontier:
        parent = frontier.pop()
        try:
            kids = Path(f"/proc/{parent}/task/{parent}/children").read_text().split()
        except OSError:
            continue
        for kid in map(int, kids):
            if kid not in found:
                found.add(kid)
                frontier.add(kid)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def start_run(workdir: Path, out: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "flowears.cli", "run", "g.yaml", "-o", out, "--batch", "4",
                             *extra], cwd=workdir, env=ENV, stderr=subprocess.PIPE, text=True)


def wait_for_output(proc: subprocess.Popen, path: Path, seconds_of_audio: float) -> None:
    """Wait until the run has written about ``seconds_of_audio`` of frames to ``path`` (frames.jsonl)."""
    need = seconds_of_audio * RATE / 128  # lines
    deadline = time.time() + 60
    while time.time() < deadline and (not path.exists() or path.read_bytes().count(b"\n") < need):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)


def assert_complete_outputs(out: Path) -> int:
    """The WAV is readable and as long as its header says; the JSON lines are whole. Returns the frames."""
    info = sf.info(str(out / "out.wav"))
    data, _ = sf.read(out / "out.wav")
    assert data.shape[0] == info.frames
    frames = [json.loads(line)["frame"] for line in (out / "frames.jsonl").read_text().splitlines()]
    assert frames == list(range(len(frames)))
    return info.frames


@pytest.mark.parametrize("signum,processes", [(signal.SIGINT, "1"), (signal.SIGTERM, "1"), (signal.SIGHUP, "1"),
                                              (signal.SIGTERM, "2"), (signal.SIGINT, "2")],
                         ids=["SIGINT", "SIGTERM", "SIGHUP", "SIGTERM-2-stages", "SIGINT-2-stages"])
def test_a_signal_stops_the_run_like_ctrl_c(workdir, signum, processes):
    out = f"out-{signal.Signals(signum).name}-{processes}"
    proc = start_run(workdir, out, "--processes", processes)
    wait_for_output(proc, workdir / out / "frames.jsonl", 2.0)
    kids = children(proc.pid)
    assert (len(kids) >= 1) == (processes == "2")
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    name = signal.Signals(signum).name
    assert proc.returncode == 128 + signum, err
    assert f"flowears: interrupted ({name}); finishing the current batch and closing outputs" in err
    assert "Traceback" not in err
    frames = assert_complete_outputs(workdir / out)
    assert RATE < frames < 60 * RATE
    run = json.loads((workdir / out / "run.json").read_text())
    assert run["status"] == "interrupted" and run["interrupted"] is True and run["signal"] == name
    assert abs(run["duration"] - frames / RATE) < 0.05
    time.sleep(0.2)
    assert not any(alive(k) for k in kids), "a pipeline stage outlived the run"


@pytest.mark.parametrize("processes", ["1", "2"])
def test_sigkill_loses_at_most_the_last_second(workdir, processes):
    out = f"out-KILL-{processes}"
    proc = start_run(workdir, out, "--processes", processes)
    wait_for_output(proc, workdir / out / "frames.jsonl", 4.0)
    kids = children(proc.pid)
    assert (len(kids) >= 1) == (processes == "2")
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.time() + 10
    while time.time() < deadline and any(alive(k) for k in kids):
        time.sleep(0.05)
    assert not any(alive(k) for k in kids), "a pipeline stage outlived its killed parent"
    written = len((workdir / out / "frames.jsonl").read_text().splitlines()) * 128
    frames = assert_complete_outputs(workdir / out)
    # the header was brought up to date at least once a second of audio (the stage that owned the file
    # closed it when its parent died, so with two stages nothing is lost at all)
    assert written - RATE - 4 * 128 <= frames <= written
    run = json.loads((workdir / out / "run.json").read_text())
    assert run["status"] == "running"  # what a killed run leaves: the folder still says what ran there


def test_run_json_is_strict_json_for_a_zero_length_input(tmp_path):
    sf.write(str(tmp_path / "empty.wav"), [[0.0, 0.0]][:0], RATE, subtype="FLOAT")
    (tmp_path / "g.yaml").write_text(textwrap.dedent("""\
        flowears: 1
        blocks:
          src: {type: io.FileSource, path: empty.wav, hop: 128}
          wav: {type: io.WavSink, path: out.wav}
        connect:
          - src -> wav
        """))
    proc = subprocess.run([sys.executable, "-m", "flowears.cli", "run", "g.yaml", "-o", "out"], cwd=tmp_path,
                          env=ENV, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "out" / "run.json").read_text()
    run = json.loads(text, parse_constant=lambda c: pytest.fail(f"run.json holds {c}, which is not JSON"))
    assert run["real_time_factor"] is None and run["duration"] == 0.0 and run["status"] == "complete"
    assert sf.info(str(tmp_path / "out" / "out.wav")).frames == 0
