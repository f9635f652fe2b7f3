"""Ros2Bus on a real DDS domain: another process reads what flowears publishes, rosbags decodes it;
a missing peer, a bad domain and a type mismatch are clear errors, in bounded time."""

from __future__ import annotations

import time

import pytest
from test_ros2_support import Peer, from_rosbags, plain, private_domain, sample_messages, typestore


@pytest.fixture
def ros2_env(monkeypatch: pytest.MonkeyPatch) -> dict:
    return private_domain(monkeypatch)


def _bus(name: str, timeout: float = 5.0):
    from flowears.blocks.ros.bus import open_bus

    return open_bus("ros2", name, timeout)


def test_ros2_another_process_reads_what_flowears_publishes(ros2_env: dict) -> None:
    from flowears.blocks.ros.ros2_types import KIND_TYPES, ros_type_name

    p = ros2_env["prefix"]
    samples = sample_messages()
    topics = {f"{p}/tracked": "manyears_tracked", f"{p}/audio": "audio", f"{p}/sst": "odas_sst",
              f"{p}/source_audio": "source_audio", f"{p}/pose": "pose", "/tf_static": "tf"}
    bus = _bus("flowears_test")
    try:
        # Latched before the peer exists: transient local keeps it for the late subscriber, as tf2 expects.
        bus.publisher("/tf_static", "tf", latched=True, depth=1)(samples["tf"])
        publishers = {t: bus.publisher(t, k) for t, k in topics.items() if t != "/tf_static"}
        peer = Peer(ros2_env["env"], topics)
        peer.wait(lambda s: len(s.matched) == len(topics), 20, "match of every topic")
        sent = []
        for i in range(20):
            for topic, publish in publishers.items():
                message = dict(samples[topics[topic]])
                if "header" in message:
                    message["header"] = {"stamp_ns": 1_000_000_000 + 16_000_000 * i, "frame_id": "mic_array"}
                publish(message)
                sent.append((topic, plain(message)))
        peer.wait(lambda s: len(s.lines) >= len(sent) + 1, 20, "message of all that were sent")
    finally:
        bus.close()
    received = peer.stop()
    store = typestore("ros2_humble")
    decoded = [(m["topic"], plain(from_rosbags(store.deserialize_cdr(m["cdr"], ros_type_name(KIND_TYPES[m["kind"]])))))
               for m in received]
    assert [m for t, m in decoded if t == "/tf_static"] == [plain(samples["tf"])]
    for topic in publishers:  # each topic in order, nothing lost or changed
        assert [m for t, m in decoded if t == topic] == [m for t, m in sent if t == topic]
    # The wire bytes are rosbags' bytes (Cyclone pads a sample to 4 bytes, as DDS does).
    for m in received:
        typename = ros_type_name(KIND_TYPES[m["kind"]])
        reference = bytes(store.serialize_cdr(store.deserialize_cdr(m["cdr"], typename), typename))
        assert m["cdr"][:len(reference)] == reference and not m["cdr"][len(reference):].strip(b"\0")
        assert len(m["cdr"]) - len(reference) < 4


def test_ros2_endpoints_carry_the_type_hash_as_ros2_does(ros2_env: dict) -> None:
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
    from cyclonedds.core import Policy
    from cyclonedds.domain import DomainParticipant

    from flowears.blocks.ros.ros2_types import TYPE_HASHES

    bus = _bus("flowears_test")
    try:
        bus.publisher(f"{ros2_env['prefix']}/pose", "pose")
        looker = DomainParticipant(ros2_env["domain"])
        reader = BuiltinDataReader(looker, BuiltinTopicDcpsPublication)
        deadline = time.monotonic() + 10
        while True:
            found = [p for p in reader.read(N=64) if p.topic_name == f"rt{ros2_env['prefix']}/pose"]
            if found or time.monotonic() > deadline:
                break
            time.sleep(0.02)
        assert found and found[0].type_name == "geometry_msgs::msg::dds_::PoseStamped_"
        assert bytes(found[0].qos[Policy.Userdata].data) == f"typehash={TYPE_HASHES['pose']};".encode()
        del reader, looker
    finally:
        bus.close()


def test_ros2_flowears_subscriber_reads_flowears_publisher(ros2_env: dict) -> None:
    sent = sample_messages()["audio"]
    got = []
    pub_bus, sub_bus = _bus("robot"), _bus("station")
    try:
        publish = pub_bus.publisher("audio", "audio")  # a relative name: /audio
        sub_bus.subscribe("/audio", "audio", got.append)
        for _ in range(3):
            publish(sent)
        deadline = time.monotonic() + 10
        while len(got) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        pub_bus.close()
        sub_bus.close()
    assert [plain(m) for m in got] == [plain(sent)] * 3


def test_ros2_no_peer_is_a_clear_error_in_bounded_time(ros2_env: dict) -> None:
    from flowears.blocks.ros.bus import BusUnavailable

    bus = _bus("station", timeout=0.5)
    try:
        start = time.monotonic()
        with pytest.raises(BusUnavailable) as info:
            bus.subscribe(f"{ros2_env['prefix']}/audio", "audio", lambda m: None)
        elapsed = time.monotonic() - start
    finally:
        bus.close()
    message = str(info.value)
    assert f"DDS domain {ros2_env['domain']} (ROS_DOMAIN_ID)" in message
    assert f"{ros2_env['prefix']}/audio (audio_utils_msgs/msg/AudioFrame" in message
    assert "no other DDS participant answered" in message and "CYCLONEDDS_URI" in message
    assert 0.5 <= elapsed < 3.0


def test_ros2_peer_without_the_topic_leaves_the_subscription_waiting(ros2_env: dict, caplog,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    # As in ROS 1 with a master: the publisher may start later, so subscribing goes on, with a warning.
    from flowears.blocks.ros import ros2

    monkeypatch.setattr(ros2, "PEER_GRACE", 0.5)   # 2 s in use; the wait ends the same way, sooner
    topic = f"{ros2_env['prefix']}/audio"
    peer = Peer(ros2_env["env"], {f"{ros2_env['prefix']}/other": "pose"})
    got = []
    bus = _bus("station", timeout=5.0)   # the peer is found well before; PEER_GRACE then ends the wait
    try:
        with caplog.at_level("WARNING", logger="flowears.blocks.ros.ros2"):
            bus.subscribe(topic, "audio", got.append)
        assert "none publishes it yet" in caplog.text and f"domain {ros2_env['domain']}" in caplog.text
        late = _bus("robot")   # the same process's participant: matches at once
        late.publisher(topic, "audio")(sample_messages()["audio"])
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        late.close()
    finally:
        bus.close()
        peer.stop()
    assert [plain(m) for m in got] == [plain(sample_messages()["audio"])]


def test_ros2_same_topic_other_type_is_named(ros2_env: dict) -> None:
    topic = f"{ros2_env['prefix']}/audio"
    peer = Peer(ros2_env["env"], {}, writers={topic: "pose"})
    bus = _bus("station", timeout=5.0)
    try:
        with pytest.raises(ValueError, match="have the type geometry_msgs::msg::dds_::PoseStamped_, not "
                                             "audio_utils_msgs::msg::dds_::AudioFrame_"):
            bus.subscribe(topic, "audio", lambda m: None)
    finally:
        bus.close()
        peer.stop()


@pytest.mark.parametrize("value, match", [("seven", "is not a number"), ("400", "outside 0..232")])
def test_ros2_bad_domain_id(ros2_env: dict, monkeypatch: pytest.MonkeyPatch, value: str, match: str) -> None:
    from flowears.blocks.ros.bus import BusUnavailable

    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    with pytest.raises(BusUnavailable, match=f"ROS_DOMAIN_ID={value!r}|ROS_DOMAIN_ID={value} "):
        _bus("station")


@pytest.mark.parametrize("name", ["/", "a//b", "/1audio", "audio/", "a b", "~audio"])
def test_ros2_bad_topic_names(name: str) -> None:
    from test_ros2_support import require_ros2

    require_ros2()
    from flowears.blocks.ros.ros2 import dds_topic_name

    with pytest.raises(ValueError, match="is not a ROS 2 topic name"):
        dds_topic_name(name, "node")
    assert dds_topic_name("~/tracked", "node") == "rt/node/tracked"
