"""The two halves over ROS 2 (Cyclone DDS): manyears-ros-robot.yaml -> rt/audio -> manyears-ros-station.yaml.

One fixture does the runs, every one in its own process on a private DDS domain (3 s of the demo,
to keep CI short): a plain Cyclone DDS reader (``test_ros2_support.py``) that keeps the raw CDR of
the station's messages and of the audio, the station, the robot playing the short file into ROS 2,
the file run of graphs/manyears.yaml on the same file, then the station again on the audio, written
to a rosbag2 by rosbags and played back raw.  rosbags decodes what the reader received.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from test_ros2_support import (
    Peer,
    from_rosbags,
    play_bag,
    private_domain,
    private_env,
    require_ros2,
    typestore,
    write_bag,
)

ROOT = Path(__file__).resolve().parents[2]
STATION = ROOT / "graphs" / "manyears-ros-station.yaml"
ROBOT = ROOT / "graphs" / "manyears-ros-robot.yaml"
STATION_SETS = ("-a", "ros=ros2", "--set", "src.stall_timeout=1.5", "--set", "src.wait=60")
HEARD = {"/manyears/tracked_sources": "manyears_tracked", "/odas/sst": "odas_sst",
         "/sources/postfiltered": "source_audio", "/tf_static": "tf", "/sources/source_1/pose": "pose",
         "/audio": "audio"}


def _flowears(*args: str, env: dict, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "flowears.cli", *args], env=env, cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, what: str, timeout: float = 90, code: int = 0) -> str:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        raise AssertionError(f"{what} did not end: {err[-3000:]}") from None
    assert (proc.returncode == 0) == (code == 0), f"{what} exited {proc.returncode}: {err[-3000:]}"
    return err


def _jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def short_wav(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 282 hops (3.008 s) of the demo recording (8 channels, 48 kHz), as a float WAV."""
    from flowears.sim import demo_input

    x, rate = sf.read(str(demo_input()), dtype="float32", frames=512 * 282)
    path = tmp_path_factory.mktemp("ros2_input") / "short.wav"
    sf.write(str(path), x, rate, subtype="FLOAT")
    return path


@pytest.fixture(scope="module")
def runs(short_wav: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    require_ros2()
    short_input = short_wav
    work = tmp_path_factory.mktemp("ros2_runs")
    env, _ = private_env()
    # the reference, graphs/manyears.yaml on the same file, meanwhile (it needs nothing of ROS)
    file_run = _flowears("run", str(ROOT / "graphs" / "manyears.yaml"), "-a", f"input={short_input}", "-o",
                         str(work / "file"), env=env, cwd=work)
    peer = Peer(env, HEARD)
    station = _flowears("run", str(STATION), "-o", str(work / "station"), *STATION_SETS, env=env, cwd=work)
    try:
        # the station's publishers (made in its blocks' start) reach the reader before any audio flows
        always = [t for t in HEARD if "pose" not in t and t != "/audio"]
        peer.wait(lambda p: set(always) <= p.matched or station.poll() is not None, 60,
                  "match of the station's publishers")
        if station.poll() is not None:
            _finish(station, "the station graph (before any audio)")
        robot = _flowears("run", str(ROBOT), "-a", "ros=ros2", "-a", f"input={short_input}", "-a", "subscribers=2",
                          "-o", str(work / "robot"), env=env, cwd=work)
        _finish(robot, "the robot graph")
        _finish(station, "the station graph")
    finally:
        station.kill()
        if sys.exc_info()[0] is not None:
            file_run.kill()
        received = peer.stop()
    _finish(file_run, "the file run")
    from flowears.blocks.ros.ros2_types import KIND_TYPES, ros_type_name

    store = typestore("ros2_humble")
    # the audio the reader received, as a rosbag2, played into the station again
    write_bag(work / "audio_bag", [m for m in received if m["topic"] == "/audio"], store)
    station = _flowears("run", str(STATION), "-o", str(work / "replay"), *STATION_SETS, env=env, cwd=work)
    play = play_bag(env, work / "audio_bag")
    _finish(play, "the bag's playback")
    _finish(station, "the station on the bag")
    heard = [{"topic": m["topic"], "kind": m["kind"],
              "msg": from_rosbags(store.deserialize_cdr(m["cdr"], ros_type_name(KIND_TYPES[m["kind"]])))}
             for m in received]
    return {"work": work, "heard": heard, "input": short_input}


def test_ros2_station_gives_the_file_runs_tracks(runs: dict) -> None:
    work = runs["work"]
    station, file = ((work / run / "tracks.jsonl").read_text().splitlines() for run in ("station", "file"))
    first = next((i for i, (a, b) in enumerate(zip(station, file)) if a != b), None)
    assert first is None, f"line {first} differs: {station[first]} != {file[first]}"
    assert len(station) == len(file)
    # separated, not postfiltered: two file runs of graphs/manyears.yaml do not always give the same
    # postfiltered bits (seen December 2026, separated and tracks identical), whatever ROS does
    wavs = sorted((work / "file" / "separated").glob("*.wav"))
    assert wavs
    for wav in wavs:
        assert (work / "station" / "separated" / wav.name).read_bytes() == wav.read_bytes()
    src = json.loads((work / "station" / "run.json").read_text())["live"]["sources"]["src"]
    assert src["messages"] == 282 and src["dropped_messages"] == 0 and src["overflows"] == 0


def test_ros2_reader_gets_the_robots_audio_equal_to_the_file(runs: dict) -> None:
    heard = [h["msg"] for h in runs["heard"] if h["kind"] == "audio"]
    assert len(heard) == 282
    assert {(m["format"], m["channel_count"], m["sampling_frequency"], m["frame_sample_count"]) for m in heard} \
        == {("float", 8, 48000, 512)}
    stamps = [m["header"]["stamp_ns"] for m in heard]
    assert all(abs(b - a - 512 / 48000 * 1e9) <= 1 for a, b in zip(stamps, stamps[1:]))   # the audio's time
    x, _ = sf.read(str(runs["input"]), dtype="float32")
    assert np.array_equal(np.concatenate([np.frombuffer(m["data"], "<f4").reshape(512, 8) for m in heard]), x)


def test_ros2_bag_of_the_audio_replayed_into_the_station_gives_the_same_tracks(runs: dict) -> None:
    work = runs["work"]
    assert (work / "replay" / "tracks.jsonl").read_text() == (work / "file" / "tracks.jsonl").read_text()
    src = json.loads((work / "replay" / "run.json").read_text())["live"]["sources"]["src"]
    assert src["messages"] == 282 and src["gaps"] == 0 and src["late_messages"] == 0


def test_ros2_reader_in_another_process_gets_tracked_sources_equal_to_tracks_jsonl(runs: dict) -> None:
    heard = [h["msg"] for h in runs["heard"] if h["kind"] == "manyears_tracked"]
    lines = _jsonl(runs["work"] / "station" / "tracks.jsonl")
    assert [m["sequence"] for m in heard] == [line["frame"] for line in lines]   # every frame, in order
    t0 = heard[0]["header"]["stamp_ns"] - round(lines[0]["t"] * 1e9)
    for msg, line in zip(heard, lines):
        assert msg["header"]["frame_id"] == "mic_array"
        assert abs(msg["header"]["stamp_ns"] - t0 - line["t"] * 1e9) < 2e3       # t has 6 decimals
        got = msg["tracked_sources"]
        assert [s["source_id"] for s in got] == [s["id"] for s in line["sources"]]
        for g, w in zip(got, line["sources"]):
            pos = g["source_pos"]
            assert np.allclose([pos["x"], pos["y"], pos["z"]], [w["x"], w["y"], w["z"]], atol=1e-6)
            assert abs(g["source_energy"] - w["activity"]) < 1e-6
            assert abs(g["longitude"] - w["azimuth"]) < 2e-3 and abs(g["latitude"] - w["elevation"]) < 2e-3
    assert sum(len(line["sources"]) for line in lines) > 100                      # the talkers were tracked


def test_ros2_reader_gets_odas_poses_and_the_static_frame(runs: dict) -> None:
    heard = runs["heard"]
    manyears = {h["msg"]["header"]["stamp_ns"]: h["msg"] for h in heard if h["kind"] == "manyears_tracked"}
    odas = [h["msg"] for h in heard if h["kind"] == "odas_sst"]
    assert len(odas) == len(manyears)
    for msg in odas:
        twin = manyears[msg["header"]["stamp_ns"]]
        assert [(s["id"], s["x"], s["y"], s["z"]) for s in msg["sources"]] == \
            [(s["source_id"], *s["source_pos"].values()) for s in twin["tracked_sources"]]
    poses = [h["msg"] for h in heard if h["kind"] == "pose"]
    first_with_1 = next(m for m in manyears.values() if any(s["source_id"] == 1 for s in m["tracked_sources"]))
    assert poses and poses[0]["header"]["stamp_ns"] == first_with_1["header"]["stamp_ns"]   # none lost
    for pose in poses:
        src = next(s for s in manyears[pose["header"]["stamp_ns"]]["tracked_sources"] if s["source_id"] == 1)
        assert np.allclose(list(pose["pose"]["position"].values()), list(src["source_pos"].values()), atol=1e-9)
    tf = [h["msg"] for h in heard if h["kind"] == "tf"]
    assert len(tf) == 1
    assert tf[0]["transforms"][0]["header"]["frame_id"] == "base_link"
    assert tf[0]["transforms"][0]["child_frame_id"] == "mic_array"


def test_ros2_reader_gets_postfiltered_audio_equal_to_the_wavs(runs: dict) -> None:
    heard = [h["msg"] for h in runs["heard"] if h["kind"] == "source_audio"]
    assert heard
    assert {(m["format"], m["channel_count"], m["sampling_frequency"]) for m in heard} == {("float", 1, 48000)}
    t0 = min(h["msg"]["header"]["stamp_ns"] for h in runs["heard"] if h["kind"] == "manyears_tracked")
    t0 -= round(_jsonl(runs["work"] / "station" / "tracks.jsonl")[0]["t"] * 1e9)    # the audio's first sample
    compared = 0
    for sid in sorted({m["source_id"] for m in heard}):
        wav, rate = sf.read(str(runs["work"] / "station" / "postfiltered" / f"source_{sid}.wav"), dtype="float32")
        for m in (m for m in heard if m["source_id"] == sid):
            at = round((m["header"]["stamp_ns"] - t0) * rate / 1e9)
            x = np.frombuffer(m["data"], "<f4")
            lo, hi = max(at, 0), min(at + len(x), len(wav))
            if hi > lo:
                assert np.array_equal(wav[lo:hi], x[lo - at:hi - at]), (sid, at)
                compared += hi - lo
    assert compared > 48000


@pytest.fixture
def ros2_env(monkeypatch: pytest.MonkeyPatch) -> dict:
    return private_domain(monkeypatch)


def test_ros2_station_names_the_topic_of_audio_with_the_wrong_channel_count(ros2_env: dict, tmp_path: Path) -> None:
    from flowears.blocks.ros.bus import open_bus

    bus = open_bus("ros2", "robot", 10.0)
    try:
        publish = bus.publisher("audio", "audio")
        station = _flowears("run", str(STATION), "-o", str(tmp_path / "station"), *STATION_SETS,
                            env=ros2_env["env"], cwd=tmp_path)
        end = time.monotonic() + 60
        while publish.connections() == 0 and time.monotonic() < end:   # the station's subscriber
            time.sleep(0.02)
        x = np.zeros((512, 4), "<f4")
        publish({"header": {"stamp_ns": 1, "frame_id": "mic_array"}, "format": "float", "channel_count": 4,
                 "sampling_frequency": 48000, "frame_sample_count": 512, "data": x.tobytes()})
        err = _finish(station, "the station", code=1)
    finally:
        bus.close()
    assert "topic audio: a message has 4 channels at 48000 Hz (float), but the graph expects 8 channels" in err


def test_ros2_station_without_any_dds_peer_says_what_to_check(ros2_env: dict, tmp_path: Path) -> None:
    start = time.monotonic()
    station = _flowears("run", str(STATION), "-o", str(tmp_path / "station"), *STATION_SETS,
                        "--set", "src.connect_timeout=1", env=ros2_env["env"], cwd=tmp_path)
    err = _finish(station, "the station", code=1)
    assert time.monotonic() - start < 30                       # a bounded retry, not a hang
    assert "block 'src' (ros.AudioSource) could not start: cannot subscribe to audio" in err
    assert f"no other DDS participant answered on DDS domain {ros2_env['domain']} (ROS_DOMAIN_ID) within 1 s" in err
    assert "internal error" not in err


RX_GRAPH = """flowears: 1
blocks:
  src: {type: ros.AudioSource, generation: ros2, node: rx, channels: 2, sample_rate: 16000, hop: 160,
        stall_timeout: 1.0, wait: 30}
  out: {type: io.WavSink, path: rx.wav}
connect:
  - src -> out
"""


def test_ros2_lost_and_reordered_audio_is_counted_and_the_timeline_kept(ros2_env: dict, tmp_path: Path) -> None:
    """Over ROS 2 as over ROS 1 (the checks are the block's): message 5 never sent, 8 sent before 7."""
    from flowears.blocks.ros.bus import open_bus

    (tmp_path / "rx.yaml").write_text(RX_GRAPH)
    rng = np.random.default_rng(3)
    hops = [rng.uniform(-0.5, 0.5, (160, 2)).astype("<f4") for _ in range(20)]
    order = [i for i in range(20) if i != 5]
    order[6], order[7] = order[7], order[6]                        # ... 6, 8, 7, 9 ...
    bus = open_bus("ros2", "robot", 10.0)
    try:
        publish = bus.publisher("audio", "audio")
        run = _flowears("run", str(tmp_path / "rx.yaml"), "-o", str(tmp_path / "out"), env=ros2_env["env"],
                        cwd=tmp_path)
        end = time.monotonic() + 60
        while publish.connections() == 0 and time.monotonic() < end:
            time.sleep(0.02)
        t0 = 1_700_000_000_000_000_000
        for i in order:
            publish({"header": {"stamp_ns": t0 + i * 10_000_000, "frame_id": "mic_array"}, "format": "float",
                     "channel_count": 2, "sampling_frequency": 16000, "frame_sample_count": 160,
                     "data": hops[i].tobytes()})
        _finish(run, "the receiving graph")
    finally:
        bus.close()
    want = np.concatenate([np.zeros_like(h) if i == 5 else h for i, h in enumerate(hops)])
    got, rate = sf.read(str(tmp_path / "out" / "rx.wav"), dtype="float32")
    assert rate == 16000 and np.array_equal(got, want)             # silence where 5 was, nothing shifted
    src = json.loads((tmp_path / "out" / "run.json").read_text())["live"]["sources"]["src"]
    assert (src["messages"], src["gaps"], src["dropped_messages"], src["reordered_messages"]) == (19, 1, 1, 1)
