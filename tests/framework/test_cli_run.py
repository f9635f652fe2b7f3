"""The command line as a user meets it: Ctrl-C, progress on terminals only, taps, profile, draw, errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import soundfile as sf

from tests.conftest import slow_block_source, write_noise

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}

SLOW = slow_block_source(0.01)


def flowears(*args: str, cwd: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flowears.cli", *args], cwd=cwd, capture_output=True, text=True,
                          env=ENV, timeout=120, **kw)


def test_ctrl_c_leaves_complete_outputs(tmp_path):
    write_noise(tmp_path / "long.wav", 30.0, channels=2, rate=16000)
    (tmp_path / "slow.py").write_text(SLOW)
    (tmp_path / "g.yaml").write_text(textwrap.dedent("""\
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
        """))
    proc = subprocess.Popen([sys.executable, "-m", "flowears.cli", "run", "g.yaml", "-o", "out", "--batch", "1",
                             "--tap", "one.out"], cwd=tmp_path, env=ENV, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    jsonl = tmp_path / "out" / "frames.jsonl"
    while time.time() < deadline and (not jsonl.exists() or jsonl.stat().st_size < 20000):
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    info = sf.info(str(tmp_path / "out" / "out.wav"))
    data, _ = sf.read(tmp_path / "out" / "out.wav")
    assert 0 < info.frames < 30 * 16000 and data.shape[0] == info.frames
    lines = jsonl.read_text().splitlines()
    frames = [json.loads(line)["frame"] for line in lines]
    assert frames == list(range(len(frames)))
    with np.load(tmp_path / "out" / "taps.npz") as z:
        assert z["one.out"].shape[0] == len(frames)
    assert json.loads((tmp_path / "out" / "run.json").read_text())["interrupted"] is True


def test_progress_only_on_a_terminal_and_profile_table(tmp_path):
    write_noise(tmp_path / "in.wav", 1.0)
    proc = flowears("run", str(ROOT / "graphs" / "passthrough.yaml"), "-a", "input=in.wav", "-o", "o",
                    "--profile", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr and "[#" not in proc.stderr  # not a terminal: no bar
    assert "real-time factor" in proc.stdout and "stft" in proc.stdout and "(scheduler)" in proc.stdout
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["sample_rate"] == 48000 and run["frame_length"] == 1024 and abs(run["duration"] - 1.0) < 1e-9


def test_progress_bar_is_drawn_on_a_terminal(tmp_path):
    import pty

    write_noise(tmp_path / "in.wav", 3.0)
    (tmp_path / "slow.py").write_text(SLOW)
    (tmp_path / "g.yaml").write_text("flowears: 1\nblocks:\n  src: {type: io.FileSource, path: in.wav}\n"
                                     "  slow: {type: ./slow.py:Slow}\n  out: {type: io.WavSink, path: o.wav}\n"
                                     "connect:\n  - src -> slow -> out\n")
    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "flowears.cli", "run", "g.yaml", "--batch", "4"], cwd=tmp_path,
                            env=ENV, stderr=follower, stdout=subprocess.DEVNULL)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=60)
    os.close(leader)
    text = b"".join(chunks).decode(errors="replace")
    assert proc.returncode == 0
    assert "[#" in text and "RTF" in text


def test_user_errors_are_one_clear_line(tmp_path):
    proc = flowears("run", "nope.yaml", cwd=tmp_path)
    assert proc.returncode == 2 and "cannot read graph file nope.yaml" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = flowears("run", str(ROOT / "graphs" / "passthrough.yaml"), "-a", "input=missing.wav", cwd=tmp_path)
    assert proc.returncode == 2 and "input file 'missing.wav' not found" in proc.stderr
    proc = flowears("blocks", "dsp.Sft", cwd=tmp_path)
    assert proc.returncode == 2 and "did you mean 'dsp.Stft'" in proc.stderr
    proc = flowears("run", str(ROOT / "graphs" / "passthrough.yaml"), "-a", "input", cwd=tmp_path)
    assert proc.returncode == 2 and "write -a name=value" in proc.stderr


def test_draw_writes_png_and_svg(tmp_path):
    write_noise(tmp_path / "in.wav", 0.2)
    for name in ("g.png", "g.svg"):
        proc = flowears("draw", str(ROOT / "graphs" / "passthrough.yaml"), "-a", "input=in.wav", "-o", name,
                        cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert (tmp_path / name).stat().st_size > 5000
    assert "io.FileSource" in (tmp_path / "g.svg").read_text()
