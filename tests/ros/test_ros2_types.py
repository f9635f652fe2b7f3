"""Our ROS 2 CDR is the bytes ROS 2 tools produce: ``rosbags`` serializes every kind the same way."""

from __future__ import annotations

import pytest
from test_ros2_support import CUSTOM_MSGS, from_rosbags, plain, require_ros2, sample_messages, to_rosbags, typestore


@pytest.fixture(scope="module", params=["ros2_humble", "ros2_jazzy"])
def store(request):
    require_ros2()
    return typestore(request.param)


@pytest.mark.parametrize("kind", ["audio", "source_audio", "manyears_tracked", "odas_sst", "pose", "tf"])
def test_ros2_cdr_equals_rosbags(store, kind: str) -> None:
    from flowears.blocks.ros.ros2_types import KIND_TYPES, from_idl, ros_type_name, to_idl

    message = sample_messages()[kind]
    typename = ros_type_name(KIND_TYPES[kind])
    ours = to_idl(kind, message).serialize(use_version_2=False)
    reference = bytes(store.serialize_cdr(to_rosbags(store, typename, message), typename))
    assert ours == reference
    assert ours[:4] == b"\x00\x01\x00\x00"  # CDR, little endian: what ROS 2 nodes write
    # Both ways: rosbags reads ours as the message, and we read rosbags' as the dictionary.
    assert plain(from_rosbags(store.deserialize_cdr(ours, typename))) == plain(message)
    assert plain(from_idl(kind, KIND_TYPES[kind].deserialize(reference))) == plain(message)


def test_ros2_type_names_are_rosidl_names() -> None:
    require_ros2()
    from flowears.blocks.ros.ros2_types import KIND_TYPES, ros_type_name

    for cls in KIND_TYPES.values():
        package, _, name = ros_type_name(cls).partition("/msg/")
        assert cls.__idl_typename__ == f"{package}::msg::dds_::{name}_"
    assert set(CUSTOM_MSGS) >= {ros_type_name(KIND_TYPES[k]) for k in ("audio", "source_audio", "odas_sst")}


def test_ros2_bad_dictionaries_are_named() -> None:
    require_ros2()
    from flowears.blocks.ros.ros2_types import to_idl

    message = sample_messages()["manyears_tracked"]
    message["tracked_sources"][0]["source_energi"] = message["tracked_sources"][0].pop("source_energy")
    with pytest.raises(ValueError, match="missing source_energy; unknown source_energi"):
        to_idl("manyears_tracked", message)
    with pytest.raises(ValueError, match="outside builtin_interfaces/Time"):
        to_idl("pose", {**sample_messages()["pose"], "header": {"stamp_ns": 2**80, "frame_id": ""}})


def test_ros2_definitions_are_the_repos_msg_files() -> None:
    """The ROS 2 definitions tested above are blocks/ros/msg/'s (the ROS 1 side's), packages renamed."""
    require_ros2()
    from pathlib import Path

    from rosbags.typesys import get_types_from_msg

    root = Path(__file__).resolve().parents[2] / "blocks" / "ros" / "msg"
    renamed = {"audio_utils": "audio_utils_msgs", "odas_ros": "odas_ros_msgs"}
    for name, text in CUSTOM_MSGS.items():
        package, _, msg = name.split("/")
        ros1_package = next(k for k, v in renamed.items() if v == package) if package in renamed.values() else package
        repo_text = (root / ros1_package / f"{msg}.msg").read_text()
        for old, new in renamed.items():
            repo_text = repo_text.replace(f"{old}/", f"{new}/")
        assert get_types_from_msg(repo_text, name) == get_types_from_msg(text, name), name


def test_ros2_audio_bytes_take_the_fast_path() -> None:
    """The audio's uint8[] goes through cyclonedds' bytes machine (same CDR, checked above): this fails
    when a cyclonedds release changes the internals ``_bytes_on_the_wire`` relies on, which would only
    make the audio 20 times slower to encode."""
    require_ros2()
    from cyclonedds.idl._machinery import BytesMachine

    from flowears.blocks.ros.ros2_types import AudioFrame, SourceAudioFrame

    for cls in (AudioFrame, SourceAudioFrame):
        assert isinstance(cls.__idl__.v1_machine.members_machines["data"], BytesMachine)


@pytest.mark.parametrize("store_name", ["ros2_jazzy", "ros2_kilted"])
def test_ros2_type_hashes_are_rosbags_rihs01(store_name: str) -> None:
    require_ros2()
    from flowears.blocks.ros.ros2_types import KIND_TYPES, TYPE_HASHES, ros_type_name

    store = typestore(store_name)
    assert TYPE_HASHES == {kind: store.hash_rihs01(ros_type_name(cls)) for kind, cls in KIND_TYPES.items()}
