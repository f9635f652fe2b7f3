"""Bad input on ROS 1: no master, lost, reordered, late and duplicated messages, the wrong channel count or
rate, no publisher, Ctrl-C while waiting.  Each runs a small receiving graph (``ros.AudioSource`` into a WAV)
against a real roscore and a plain rospy publisher (``ros1_helpers.py publish``) in other processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from ros1_helpers import flowears, free_port, helper, ramp, require_ros1, wait_line

RATE, LENGTH, CHANNELS = 16000, 160, 2
GRAPH = f"""flowears: 1
blocks:
  src: {{type: ros.AudioSource, node: rx, channels: {CHANNELS}, sample_rate: {RATE}, hop: {LENGTH},
        stall_timeout: 1.0, wait: 30}}
  out: {{type: io.WavSink, path: rx.wav}}
connect:
  - src -> out
"""


def _graph(tmp_path: Path) -> Path:
    (tmp_path / "rx.yaml").write_text(GRAPH)
    return tmp_path / "rx.yaml"


def _receive(tmp_path: Path, env: dict, plan: dict, *sets: str) -> tuple[int, str, Path]:
    """Run the receiving graph while the publisher sends ``plan``; its exit code, stderr and run folder."""
    (tmp_path / "plan.json").write_text(json.dumps({"channels": CHANNELS, "rate": RATE, "length": LENGTH,
                                                    "t0_ns": 1_700_000_000_000_000_000, **plan}))
    run = flowears("run", str(_graph(tmp_path)), "-o", str(tmp_path / "out"), *sets, env=env, cwd=tmp_path)
    pub = helper("publish", "/audio", str(tmp_path / "plan.json"), env=env, cwd=tmp_path)
    wait_line(pub, "published")
    pub.wait(30)
    _, err = run.communicate(timeout=60)
    return run.returncode, err, tmp_path / "out"


def test_ros1_no_master_is_named_with_a_bounded_retry(tmp_path: Path) -> None:
    require_ros1()
    port = free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_HOME": str(tmp_path)}
    t = time.monotonic()
    run = flowears("run", str(_graph(tmp_path)), "-o", str(tmp_path / "out"), "--set", "src.connect_timeout=1.5",
                   env=env, cwd=tmp_path)
    _, err = run.communicate(timeout=60)
    took = time.monotonic() - t
    assert run.returncode == 1, err
    assert f"no ROS master at http://127.0.0.1:{port}" in err and "attempts over 1.5 s" in err, err
    assert "roscore" in err and "ROS_MASTER_URI" in err
    assert took < 15, took


def test_ros1_lost_reordered_late_messages_are_counted_and_placed_by_stamp(roscore: dict, tmp_path: Path) -> None:
    order = [k for k in range(60) if k not in (5, 10, 30, 31, 32, 20, 50)]
    order.insert(order.index(21) + 1, 20)          # 20 after 21: put back in place
    order.insert(order.index(56) + 1, 50)          # 50 after 56: within the 0.1 s window, put back
    order.insert(order.index(40) + 1, 40)          # 40 twice: the second dropped
    order.append(5)                                # 5 at the very end: its place is silence by then
    jitter = {"3": 60_000, "7": -60_000}           # about one sample of jitter: taken as on time
    code, err, out = _receive(tmp_path, roscore, {"order": order, "jitter_ns": jitter})
    assert code == 0, err
    got, rate = sf.read(str(out / "rx.wav"), dtype="float32")
    assert rate == RATE and got.shape == (60 * LENGTH, CHANNELS)
    want = ramp(0, 60 * LENGTH, CHANNELS)
    for k in (5, 10, 30, 31, 32):
        want[k * LENGTH:(k + 1) * LENGTH] = 0     # silence where they were, nothing shifted
    np.testing.assert_array_equal(got, want)
    src = json.loads((out / "run.json").read_text())["live"]["sources"]["src"]
    assert (src["messages"], src["gaps"], src["dropped_messages"], src["gap_samples"]) == (len(order), 3, 5, 800)
    assert (src["reordered_messages"], src["late_messages"]) == (2, 2)
    assert "5 messages missing (3 gaps, 800 samples of silence" in err, err


@pytest.mark.parametrize("plan, words", [
    ({"channels": 4, "order": [0, 1, 2]}, ["a message has 4 channels at 16000 Hz", "expects 2 channels"]),
    ({"msg_rate": 8000, "order": [0, 1, 2]}, ["at 8000 Hz", "expects 2 channels (channels) at 16000 Hz"]),
], ids=["channels", "rate"])
def test_ros1_wrong_channel_count_or_rate_names_the_topic(roscore: dict, tmp_path: Path, plan: dict,
                                                          words: list[str]) -> None:
    code, err, _ = _receive(tmp_path, roscore, plan)
    assert code == 1, err
    assert "topic audio" in err, err
    for w in words:
        assert w in err, err


def test_ros1_no_publisher_within_wait_is_an_error(roscore: dict, tmp_path: Path) -> None:
    run = flowears("run", str(_graph(tmp_path)), "-o", str(tmp_path / "out"), "--set", "src.wait=1",
                   env=roscore, cwd=tmp_path)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 1, err
    assert "no audio on topic audio within 1 s" in err and "rostopic info audio" in err, err


def test_ros1_ctrl_c_while_waiting_stops_at_once_with_outputs_closed(roscore: dict, tmp_path: Path) -> None:
    run = flowears("run", str(_graph(tmp_path)), "-o", str(tmp_path / "out"), env=roscore, cwd=tmp_path)
    deadline = time.monotonic() + 30
    while not (tmp_path / "out" / "rx.wav").exists() and time.monotonic() < deadline:
        time.sleep(0.05)                          # every block started: the source waits for audio
    time.sleep(0.5)
    t = time.monotonic()
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=30)
    assert run.returncode == 130, err
    assert time.monotonic() - t < 5
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    assert info["status"] == "interrupted"
    assert sf.info(str(tmp_path / "out" / "rx.wav")).frames == 0


def test_ros1_topic_of_another_type_is_named(roscore: dict, tmp_path: Path) -> None:
    # a topic of its own: the master remembers a topic's type after its publishers leave
    other = subprocess.Popen(["rostopic", "pub", "-r", "5", "/typed", "std_msgs/String", "data: hi"], env=roscore,
                             cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 20
        while "/typed" not in subprocess.run(["rostopic", "list"], env=roscore, capture_output=True,
                                             text=True).stdout and time.monotonic() < deadline:
            time.sleep(0.1)
        run = flowears("run", str(_graph(tmp_path)), "-o", str(tmp_path / "out"), "--set", "src.topic=typed",
                       env=roscore, cwd=tmp_path)
        _, err = run.communicate(timeout=60)
    finally:
        os.killpg(other.pid, signal.SIGINT)
        other.wait(10)
    assert run.returncode == 1, err
    assert "cannot subscribe to typed: topic /typed carries std_msgs/String messages, not audio_utils/AudioFrame" \
        in err, err


def test_ros1_rosnode_kill_stops_the_run_as_sigterm(roscore: dict, tmp_path: Path) -> None:
    run = flowears("run", str(_graph(tmp_path)), "-o", str(tmp_path / "out"), env=roscore, cwd=tmp_path)
    deadline = time.monotonic() + 30
    while not (tmp_path / "out" / "rx.wav").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    kill = subprocess.run(["rosnode", "kill", "/rx"], env=roscore, capture_output=True, text=True, timeout=30)
    assert kill.returncode == 0, kill.stderr
    _, err = run.communicate(timeout=30)
    assert run.returncode == 143, err
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "interrupted"


def test_ros1_ctrl_c_mid_stream_loses_nothing_published(roscore: dict, tmp_path: Path) -> None:
    """Interrupted while audio flows: the WAV is valid and every hop it holds went out on the echo topic."""
    (tmp_path / "echo.yaml").write_text(GRAPH.replace("connect:", "  echo: {type: ros.AudioSink, node: rx, topic: "
                                                      "echo, stamps: stream}\nconnect:\n  - src -> echo"))
    listener = helper("listen", str(tmp_path / "heard.jsonl"), "/echo:audio", env=roscore, cwd=tmp_path)
    wait_line(listener, "md5")
    run = flowears("run", str(tmp_path / "echo.yaml"), "-o", str(tmp_path / "out"), env=roscore, cwd=tmp_path)
    wait_line(listener, "connected")           # the run's blocks started: rx.wav holds its header only
    wav = tmp_path / "out" / "rx.wav"
    header = wav.stat().st_size
    (tmp_path / "plan.json").write_text(json.dumps({"channels": CHANNELS, "rate": RATE, "length": LENGTH,
                                                    "t0_ns": 10**18, "order": list(range(300)), "interval": 0.01}))
    pub = helper("publish", "/audio", str(tmp_path / "plan.json"), env=roscore, cwd=tmp_path)
    deadline = time.monotonic() + 30
    while wav.stat().st_size <= header and time.monotonic() < deadline:
        time.sleep(0.02)                       # audio flows: the run wrote some (the plan takes 3 s)
    time.sleep(0.2)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=30)
    pub.kill()                                 # the rest of the plan would go to nobody
    pub.communicate(timeout=30)
    listener.stdin.close()
    listener.wait(30)
    assert run.returncode == 130, err
    got, _ = sf.read(str(tmp_path / "out" / "rx.wav"), dtype="float32")
    heard = [json.loads(line)["msg"] for line in (tmp_path / "heard.jsonl").read_text().splitlines()]
    assert 0 < len(got) < 300 * LENGTH and len(heard) * LENGTH == len(got)
    echoed = np.concatenate([np.asarray(m["data"], np.float32).reshape(-1, CHANNELS) for m in heard])
    np.testing.assert_array_equal(echoed, got)
    np.testing.assert_array_equal(got, ramp(0, len(got), CHANNELS))
    assert [m["header"]["stamp_ns"] for m in heard] == [round(k * LENGTH * 1e9 / RATE) for k in range(len(heard))]
