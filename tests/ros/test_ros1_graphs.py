"""The two halves over a real roscore: graphs/manyears-ros-robot.yaml -> /audio -> graphs/manyears-ros-station.yaml.

One fixture does the runs (few, on 3 s of the demo, to keep CI short): a plain rospy listener in
another process with its own copy of manyears_ros' message; ``rosbag record`` of /audio; the
station; the robot playing the short file into ROS; then the file run of graphs/manyears.yaml on the
same file, and the station again on ``rosbag play`` of the recording.  The tests then compare.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from ros1_helpers import ROOT, flowears, helper, wait_line

MANYEARS_MD5 = "001908c0eeb8958ce0b3f7443ad1ff4d"
STATION = ROOT / "graphs" / "manyears-ros-station.yaml"
ROBOT = ROOT / "graphs" / "manyears-ros-robot.yaml"
STATION_SETS = ("--set", "src.stall_timeout=1.5", "--set", "src.wait=60")


def _finish(proc: subprocess.Popen, what: str, timeout: float = 90) -> str:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"{what} did not end: {err[-3000:]}") from None
    assert proc.returncode == 0, f"{what} exited {proc.returncode}: {err[-3000:]}"
    return err


def _jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def runs(roscore: dict, short_input: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    work = tmp_path_factory.mktemp("ros1_runs")
    env = roscore
    procs: list[subprocess.Popen] = []
    record = None
    try:
        # the reference, graphs/manyears.yaml on the same file, meanwhile (it needs nothing of ROS)
        file_run = flowears("run", str(ROOT / "graphs" / "manyears.yaml"), "-a", f"input={short_input}", "-o",
                            str(work / "file"), env=env, cwd=work)
        procs.append(file_run)
        listener = helper("listen", str(work / "heard.jsonl"), "/manyears/tracked_sources:manyears",
                          "/odas/sst:odas", "/sources/postfiltered:source_audio", "/tf_static:tf",
                          "/sources/source_1/pose:pose?", env=env, cwd=work)
        procs.append(listener)
        md5_line = wait_line(listener, "md5")[-1]
        bag = work / "audio.bag"
        record = subprocess.Popen(["rosbag", "record", "-q", "-O", str(bag), "/audio"], env=env, cwd=work,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                  start_new_session=True)
        procs.append(record)
        station = flowears("run", str(STATION), "-o", str(work / "station"), *STATION_SETS, env=env, cwd=work)
        procs.append(station)
        wait_line(listener, "connected", timeout=60)     # the station's publishers reach the listener
        # --pace: the file at the speed of a sound card; unpaced (60 times faster here) rosbag record's queue
        # of 100 messages overflows and it drops messages
        robot = flowears("run", str(ROBOT), "-a", f"input={short_input}", "-a", "subscribers=2", "--pace", "-o",
                         str(work / "robot"), env=env, cwd=work)
        procs.append(robot)
        _finish(robot, "the robot graph")
        station_err = _finish(station, "the station graph")
        os.killpg(record.pid, signal.SIGINT)             # rosbag closes the bag on SIGINT
        record.wait(30)
        listener.stdin.close()
        listener.wait(30)
        _finish(file_run, "the file run")
        # the bag, replayed into the station
        station2 = flowears("run", str(STATION), "-o", str(work / "replay"), *STATION_SETS, env=env, cwd=work)
        procs.append(station2)
        # at 3 times the recorded rate (the station places audio by its stamps, not by when it comes), with an
        # outgoing queue for the whole bag (282 messages) rather than rosbag's 100
        play = subprocess.run(["rosbag", "play", "-q", "-r", "3", "--queue=1000", "--wait-for-subscribers", str(bag)],
                              env=env, cwd=work, capture_output=True, text=True, timeout=90)
        assert play.returncode == 0, play.stderr
        _finish(station2, "the station on the replayed bag")
    finally:
        for proc in procs:                               # what a failure left running
            if proc.poll() is None:
                if proc is record:
                    os.killpg(proc.pid, signal.SIGKILL)  # rosbag record and the recorder it started
                else:
                    proc.kill()
                proc.wait()
    return {"work": work, "md5": md5_line.split()[1:], "heard": _jsonl(work / "heard.jsonl"),
            "station_err": station_err}


def test_ros1_listener_reads_manyears_messages_equal_to_tracks_jsonl(runs: dict) -> None:
    assert runs["md5"][0] == MANYEARS_MD5            # the listener's own copy of the message
    heard = [h for h in runs["heard"] if h["kind"] == "manyears"]
    assert heard and {h["md5"] for h in heard} == {MANYEARS_MD5}
    assert {h["type"] for h in heard} == {"manyears_ros/ManyEarsTrackedAudioSource"}
    lines = _jsonl(runs["work"] / "station" / "tracks.jsonl")
    assert [h["msg"]["sequence"] for h in heard] == [line["frame"] for line in lines]
    t0 = heard[0]["msg"]["header"]["stamp_ns"] - round(lines[0]["t"] * 1e9)
    for h, line in zip(heard, lines):
        msg = h["msg"]
        assert msg["header"]["frame_id"] == "mic_array"
        assert abs(msg["header"]["stamp_ns"] - t0 - line["t"] * 1e9) < 2e3     # t has 6 decimals
        got = [(s["source_id"], s["x"], s["y"], s["z"], s["source_energy"], s["longitude"], s["latitude"])
               for s in msg["tracked_sources"]]
        want = [(s["id"], s["x"], s["y"], s["z"], s["activity"], s["azimuth"], s["elevation"]) for s in line["sources"]]
        assert [g[0] for g in got] == [w[0] for w in want]
        for g, w in zip(got, want):
            assert np.allclose(g[1:4], w[1:4], atol=1e-6) and abs(g[4] - w[4]) < 1e-6
            assert abs(g[5] - w[5]) < 2e-3 and abs(g[6] - w[6]) < 2e-3           # degrees, float32
    assert sum(len(line["sources"]) for line in lines) > 100                     # the scene's talkers were tracked


def test_ros1_odas_poses_and_static_frame(runs: dict) -> None:
    heard = runs["heard"]
    manyears = {h["msg"]["header"]["stamp_ns"]: h["msg"] for h in heard if h["kind"] == "manyears"}
    odas = [h["msg"] for h in heard if h["kind"] == "odas"]
    assert len(odas) == len(manyears)
    for msg in odas:
        twin = manyears[msg["header"]["stamp_ns"]]
        assert [(s["id"], round(s["x"], 9)) for s in msg["sources"]] == \
            [(s["source_id"], round(s["x"], 9)) for s in twin["tracked_sources"]]
    poses = [h["msg"] for h in heard if h["kind"] == "pose"]
    assert poses, "no PoseStamped of source 1"
    for pose in poses:
        src = next(s for s in manyears[pose["header"]["stamp_ns"]]["tracked_sources"] if s["source_id"] == 1)
        assert np.allclose(pose["position"], [src["x"], src["y"], src["z"]], atol=1e-9)   # 1 m along it
        qx, qy, qz, qw = pose["orientation"]                                            # x axis -> direction
        x_axis = [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qz * qw), 2 * (qx * qz - qy * qw)]
        assert np.allclose(x_axis, pose["position"], atol=1e-6)
    tf = [h["msg"] for h in heard if h["kind"] == "tf"]
    assert tf and tf[0]["transforms"][0]["parent"] == "base_link" and tf[0]["transforms"][0]["child"] == "mic_array"


def test_ros1_postfiltered_audio_per_source_matches_the_wavs(runs: dict) -> None:
    heard = [h["msg"] for h in runs["heard"] if h["kind"] == "source_audio"]
    assert heard
    t0 = min(h["msg"]["header"]["stamp_ns"] for h in runs["heard"] if h["kind"] == "manyears")
    t0 -= round(_jsonl(runs["work"] / "station" / "tracks.jsonl")[0]["t"] * 1e9)   # the audio's first sample
    compared = 0
    for sid in sorted({m["source_id"] for m in heard}):
        wav, rate = sf.read(str(runs["work"] / "station" / "postfiltered" / f"source_{sid}.wav"), dtype="float32")
        for m in (m for m in heard if m["source_id"] == sid):
            at = round((m["header"]["stamp_ns"] - t0) * rate / 1e9)
            x = np.asarray(m["data"], np.float32)
            lo, hi = max(at, 0), min(at + len(x), len(wav))
            if hi > lo:
                assert np.array_equal(wav[lo:hi], x[lo - at:hi - at]), (sid, at)
                compared += hi - lo
    assert compared > 48000


def test_ros1_station_gives_the_file_runs_tracks(runs: dict) -> None:
    work = runs["work"]
    assert (work / "station" / "tracks.jsonl").read_text() == (work / "file" / "tracks.jsonl").read_text()
    for wav in sorted((work / "file" / "postfiltered").glob("*.wav")):
        assert (work / "station" / "postfiltered" / wav.name).read_bytes() == wav.read_bytes()
    info = json.loads((work / "station" / "run.json").read_text())
    src = info["live"]["sources"]["src"]
    assert src["messages"] == 282 and src["dropped_messages"] == 0 and src["overflows"] == 0


def test_ros1_bag_replayed_into_the_station_gives_the_same_tracks(runs: dict) -> None:
    work = runs["work"]
    assert (work / "replay" / "tracks.jsonl").read_text() == (work / "file" / "tracks.jsonl").read_text()
    src = json.loads((work / "replay" / "run.json").read_text())["live"]["sources"]["src"]
    assert src["messages"] == 282 and src["gaps"] == 0 and src["late_messages"] == 0


def test_ros1_station_graph_is_manyears_yaml_with_ros_ends() -> None:
    """The station repeats graphs/manyears.yaml's blocks, parameters and edges (the format cannot include a
    graph with its source swapped): this keeps the copy in sync."""
    from flowears.graph import load_graph

    base = load_graph(ROOT / "graphs" / "manyears.yaml")
    station = load_graph(STATION)
    for node_id, node in base.nodes.items():
        if node_id == "src":
            continue
        assert node_id in station.nodes, f"the station lacks {node_id} of graphs/manyears.yaml"
        other = station.nodes[node_id]
        assert (other.type_name, other.params) == (node.type_name, node.params), node_id
    edges = {str(e) for e in station.edges}
    missing = [str(e) for e in base.edges if str(e) not in edges]
    assert not missing, f"edges of graphs/manyears.yaml missing from the station: {missing}"
    assert station.nodes["src"].type_name == "ros.AudioSource"
    extra = set(station.nodes) - set(base.nodes)
    assert extra == {"ros_tracks", "ros_separated", "ros_postfiltered"}
    shared = set(base.args) - {"input"}
    assert {a: base.args[a].default for a in shared} == {a: station.args[a].default for a in shared}

