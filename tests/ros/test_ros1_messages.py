"""ROS 1 messages: generated from blocks/ros/msg/ without catkin, with the md5 sums their packages have, and
every kind's dictionary through genpy's bytes and back.  genpy only (no node: nothing starts a thread)."""

from __future__ import annotations

import io
import os
import sys

import numpy as np
import pytest
from ros1_helpers import DEFINITIONS, require_ros1

MANYEARS_MD5 = "001908c0eeb8958ce0b3f7443ad1ff4d"


@pytest.fixture(scope="module")
def ros1():
    require_ros1()
    from flowears.blocks.ros import ros1, ros1_msgs

    path = list(sys.path)
    ros1_msgs.import_ros1()
    yield ros1
    sys.path[:] = path     # Debian's dist-packages out again: later tests import only their own packages


def test_ros1_manyears_message_has_manyears_ros_md5(ros1) -> None:
    from flowears.blocks.ros.ros1_msgs import message_class

    cls = message_class("manyears_ros/ManyEarsTrackedAudioSource")
    assert cls._md5sum == MANYEARS_MD5
    assert cls._type == "manyears_ros/ManyEarsTrackedAudioSource"
    assert message_class("manyears_ros/SourceInfo")._slot_types == [
        "uint32", "geometry_msgs/Point", "float32", "float32", "float32", "float32[]"]


def test_ros1_generated_messages_match_their_packages_definitions(ros1) -> None:
    """Each of our .msg files gives the md5 of the definition its package publishes (tests/ros/ros1_helpers.py)."""
    import genpy.dynamic

    from flowears.blocks.ros.ros1_msgs import message_class

    for ros_type, text in DEFINITIONS.items():
        theirs = genpy.dynamic.generate_dynamic(ros_type, text)[ros_type]
        assert message_class(ros_type)._md5sum == theirs._md5sum, ros_type


def test_ros1_generation_is_cached_by_the_definitions(ros1, tmp_path, monkeypatch) -> None:
    from flowears.blocks.ros import ros1_msgs

    monkeypatch.setenv("FLOWEARS_CACHE", str(tmp_path))
    first = ros1_msgs.generated_dir()
    assert first.parent == tmp_path / "ros1-msg" and (first / "manyears_ros" / "msg" / "__init__.py").is_file()
    stamp = os.stat(first / "complete").st_mtime_ns
    assert ros1_msgs.generated_dir() == first and os.stat(first / "complete").st_mtime_ns == stamp


def _roundtrip(ros1, kind: str, d: dict) -> dict:
    from flowears.blocks.ros.ros1_msgs import message_class

    cls = message_class(ros1.TYPES[kind])
    buf = io.BytesIO()
    ros1.to_msg(cls, d).serialize(buf)
    back = cls()
    back.deserialize(buf.getvalue())
    return ros1.from_msg(back)


def test_ros1_every_kind_round_trips_through_genpy(ros1) -> None:
    header = {"stamp_ns": 1_700_000_123_456_789_012, "frame_id": "mic_array"}
    audio = {"header": header, "format": "float", "channel_count": 2, "sampling_frequency": 48000,
             "frame_sample_count": 3, "data": np.arange(6, dtype="<f4")}
    got = _roundtrip(ros1, "audio", audio)
    assert got["header"]["stamp_ns"] == header["stamp_ns"] and got["header"]["frame_id"] == "mic_array"
    assert got["data"] == np.arange(6, dtype="<f4").tobytes() and got["channel_count"] == 2
    got = _roundtrip(ros1, "source_audio", {**audio, "source_id": 7, "channel_count": 1})
    assert got["source_id"] == 7
    tracked = {"header": header, "sequence": 12, "tracked_sources": [
        {"source_id": 3, "source_pos": {"x": 0.6, "y": 0.8, "z": 0.0}, "longitude": 53.13, "latitude": 0.0,
         "source_energy": 0.9, "separation_data": np.array([0.5, -0.25], np.float32)}]}
    got = _roundtrip(ros1, "manyears_tracked", tracked)
    s = got["tracked_sources"][0]
    assert got["sequence"] == 12 and s["source_id"] == 3 and s["source_pos"] == {"x": 0.6, "y": 0.8, "z": 0.0}
    assert np.array_equal(s["separation_data"], [0.5, -0.25]) and abs(s["longitude"] - 53.13) < 1e-4
    odas = {"header": header, "sources": [{"id": 4, "x": 0.0, "y": 1.0, "z": 0.0, "activity": 0.5}]}
    assert _roundtrip(ros1, "odas_sst", odas)["sources"] == odas["sources"]
    pose = {"header": header, "pose": {"position": {"x": 1.0, "y": 2.0, "z": 3.0},
                                       "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
    assert _roundtrip(ros1, "pose", pose)["pose"] == pose["pose"]
    tf = {"transforms": [{"header": header, "child_frame_id": "mic_array", "transform": {
        "translation": {"x": 0.1, "y": 0.0, "z": 0.5}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}]}
    got = _roundtrip(ros1, "tf", tf)["transforms"][0]
    assert got["child_frame_id"] == "mic_array" and got["transform"] == tf["transforms"][0]["transform"]
