"""Helpers of the ROS 2 tests (no tests here), and the DDS reader they run in another process.

Each test gets its own DDS domain (a random ``ROS_DOMAIN_ID`` and discovery tag) and a Cyclone
configuration that keeps discovery on the loopback interface with multicast off, so parallel runs
on one machine, or machines on one network, do not see each other.  ``rosbags`` is the reference
for the bytes: our custom message definitions are registered in its ROS 2 typestores from their
``.msg`` text.

Run as a script, it is that other process: ``python test_ros2_support.py TOPIC:KIND ...`` subscribes
with plain Cyclone DDS readers (flowears' IDL classes only give the topics their type names: nothing
of flowears decodes there), prints ``matched TOPIC`` once a publisher matched, one JSON line per
message with the raw CDR bytes as they came off the wire, and exits when its stdin closes;
``+TOPIC:KIND`` creates a writer of that topic instead (which publishes nothing).  ``--play BAG
SECONDS`` plays a rosbag2 into the domain, every message's raw CDR as it is in the bag.
"""

from __future__ import annotations

import importlib.util
import json
import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent



def localhost_config(tag: str) -> str:
    """Cyclone DDS configuration: discovery on 127.0.0.1 only, unicast to the local participant
    indices, and only with participants of the same ``tag`` (another run on the same domain id is
    not even seen)."""
    return ('<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/>'
            "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
            f"<Tag>{tag}</Tag><ParticipantIndex>auto</ParticipantIndex>"
            '<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers>'
            "</Discovery></Domain></CycloneDDS>")


def private_env() -> tuple[dict, int]:
    """The environment of a private domain (a random ``ROS_DOMAIN_ID`` and discovery tag), and its id."""
    rng = random.SystemRandom()
    domain = rng.randint(1, 232)
    return {**os.environ, "ROS_DOMAIN_ID": str(domain),
            "CYCLONEDDS_URI": localhost_config(f"flowears-test-{rng.randrange(16**8):08x}")}, domain

#: The ROS 2 definitions of the messages that are not in rosbags' stores (as their packages define them).
CUSTOM_MSGS = {
    "audio_utils_msgs/msg/AudioFrame": "std_msgs/Header header\nstring format\nuint32 channel_count\n"
                                       "uint32 sampling_frequency\nuint32 frame_sample_count\nuint8[] data\n",
    "flowears_msgs/msg/SourceAudioFrame": "std_msgs/Header header\nuint32 source_id\nstring format\n"
                                          "uint32 channel_count\nuint32 sampling_frequency\n"
                                          "uint32 frame_sample_count\nuint8[] data\n",
    "manyears_ros/msg/SourceInfo": "uint32 source_id\ngeometry_msgs/Point source_pos\nfloat32 longitude\n"
                                   "float32 latitude\nfloat32 source_energy\nfloat32[] separation_data\n",
    "manyears_ros/msg/ManyEarsTrackedAudioSource": "std_msgs/Header header\nuint32 sequence\n"
                                                   "SourceInfo[] tracked_sources\n",
    "odas_ros_msgs/msg/OdasSst": "int64 id\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 activity\n",
    "odas_ros_msgs/msg/OdasSstArrayStamped": "std_msgs/Header header\nodas_ros_msgs/OdasSst[] sources\n",
}


def require_ros2() -> None:
    """Skip (or, with ``FLOWEARS_REQUIRE_ROS=1``, fail) when cyclonedds or rosbags is missing."""
    missing = [name for name in ("cyclonedds", "rosbags") if importlib.util.find_spec(name) is None]
    if missing:
        msg = f"ROS 2 test packages missing: {', '.join(missing)} (pip install -e '.[test]')"
        if os.environ.get("FLOWEARS_REQUIRE_ROS", "") not in ("", "0"):
            pytest.fail(msg)
        pytest.skip(msg)


def private_domain(monkeypatch: pytest.MonkeyPatch) -> dict:
    """A private DDS domain for a test (its ``ros2_env`` fixture): ``ROS_DOMAIN_ID`` and
    ``CYCLONEDDS_URI`` set; the environment a peer process needs, the domain and a topic prefix."""
    require_ros2()
    env, domain = private_env()
    monkeypatch.setenv("ROS_DOMAIN_ID", env["ROS_DOMAIN_ID"])
    monkeypatch.setenv("CYCLONEDDS_URI", env["CYCLONEDDS_URI"])
    return {"env": env, "domain": domain, "prefix": f"/t{random.SystemRandom().randrange(16**6):06x}"}


def typestore(store: str = "ros2_humble"):
    """rosbags' typestore of ``store`` with :data:`CUSTOM_MSGS` registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores(store))
    types: dict = {}
    for name, text in CUSTOM_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def to_rosbags(ts, typename: str, value: dict):
    """A rosbags message of ``typename`` from a bus dictionary (``header`` as ``stamp_ns``/``frame_id``)."""
    from rosbags.typesys.base import Nodetype

    if typename == "std_msgs/msg/Header":
        sec, nanosec = divmod(value["stamp_ns"], 1_000_000_000)
        time_cls = ts.types["builtin_interfaces/msg/Time"]
        return ts.types[typename](stamp=time_cls(sec=sec, nanosec=nanosec), frame_id=value["frame_id"])
    kwargs = {}
    for name, (nodetype, desc) in ts.fielddefs[typename][1]:
        v = value[name]
        if nodetype == Nodetype.NAME:
            kwargs[name] = to_rosbags(ts, desc, v)
        elif nodetype == Nodetype.BASE:
            kwargs[name] = v
        else:
            (sub_type, sub_desc), _ = desc
            if sub_type == Nodetype.BASE:
                dtype = np.dtype(sub_desc[0])
                kwargs[name] = (np.frombuffer(v, dtype) if isinstance(v, bytes) else np.asarray(v, dtype)).copy()
            else:
                kwargs[name] = [to_rosbags(ts, sub_desc, item) for item in v]
    return ts.types[typename](**kwargs)


def from_rosbags(msg) -> dict | list | object:
    """The bus dictionary of a rosbags message (``uint8[]`` as bytes, other arrays as lists)."""
    typename = getattr(msg, "__msgtype__", None)
    if typename == "std_msgs/msg/Header":
        return {"stamp_ns": msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec, "frame_id": msg.frame_id}
    if typename is not None:
        return {name: from_rosbags(getattr(msg, name)) for name in msg.__dataclass_fields__
                if name != "__msgtype__"}
    if isinstance(msg, np.ndarray):
        return msg.tobytes() if msg.dtype == np.uint8 else msg.tolist()
    if isinstance(msg, list):
        return [from_rosbags(m) for m in msg]
    return msg


def plain(value):
    """``value`` with numpy arrays as lists (uint8 ones as bytes), for exact comparisons."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tobytes() if value.dtype == np.uint8 else value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def sample_messages(prefix: str = "") -> dict[str, dict]:
    """One message dictionary of every kind, with values every type holds exactly (float32 ones too)."""
    header = {"stamp_ns": 1_734_567_890_123_456_789, "frame_id": "mic_array"}
    audio = {"format": "signed_16", "channel_count": 4, "sampling_frequency": 16000, "frame_sample_count": 3,
             "data": np.arange(-6, 6, dtype="<i2").tobytes()}
    return {
        "audio": {"header": header, **audio},
        "source_audio": {"header": header, "source_id": 7, "format": "float", "channel_count": 1,
                         "sampling_frequency": 16000, "frame_sample_count": 3,
                         "data": np.array([0.5, -0.25, 1.0], "<f4").tobytes()},
        "manyears_tracked": {"header": header, "sequence": 42, "tracked_sources": [
            {"source_id": 3, "source_pos": {"x": 0.5, "y": -0.125, "z": 0.75}, "longitude": -14.0,
             "latitude": 48.5, "source_energy": 0.375, "separation_data": [0.5, -0.5, 0.25]},
            {"source_id": 9, "source_pos": {"x": -1.0, "y": 0.0, "z": 0.0}, "longitude": 180.0,
             "latitude": 0.0, "source_energy": 1.0, "separation_data": []}]},
        "odas_sst": {"header": header, "sources": [
            {"id": 3, "x": 0.5, "y": -0.125, "z": 0.75, "activity": 0.9},
            {"id": 2**40, "x": 0.1, "y": 0.2, "z": 0.3, "activity": 0.0}]},
        "pose": {"header": header, "pose": {"position": {"x": 0.1, "y": 0.2, "z": 0.3},
                                            "orientation": {"x": 0.0, "y": 0.0, "z": 0.7071, "w": 0.7071}}},
        "tf": {"transforms": [
            {"header": {"stamp_ns": 5, "frame_id": "base_link"}, "child_frame_id": "mic_array",
             "transform": {"translation": {"x": 0.0, "y": 0.0, "z": 1.2},
                           "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}]},
    }


class Peer:
    """The other process: a plain Cyclone DDS reader of some topics (see the module's docstring).

    A peer that a test did not stop (it failed first) is killed after the test (``conftest.py``): its
    reader thread would otherwise stay for the rest of the session, and the scheduler forks no stages
    in a process that runs other threads.
    """

    running: set[Peer] = set()

    def __init__(self, env: dict, topics: dict[str, str], writers: dict[str, str] | None = None) -> None:
        specs = [f"{t}:{k}" for t, k in topics.items()] + [f"+{t}:{k}" for t, k in (writers or {}).items()]
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__)), *specs],
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        Peer.running.add(self)
        self.lines: list[dict] = []
        self.matched: set[str] = set()
        self._ready = threading.Event()
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        if not self._ready.wait(30):
            self.proc.kill()
            pytest.fail(f"the DDS peer did not start: {self.proc.stderr.read()}")

    def _read(self) -> None:
        for line in self.proc.stdout:
            item = json.loads(line)
            with self._changed:
                if item.get("ready"):
                    self._ready.set()
                elif "matched" in item:
                    self.matched.add(item["matched"])
                else:
                    self.lines.append(item)
                self._changed.notify_all()

    def wait(self, predicate, timeout: float, what: str) -> None:
        """Wait until ``predicate(self)`` holds, or fail saying ``what`` was awaited."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while not predicate(self):
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    pytest.fail(f"the DDS peer: no {what} within {timeout:g} s "
                                f"(matched {sorted(self.matched)}, {len(self.lines)} messages)")
                self._changed.wait(min(left, 0.2))

    def stop(self) -> list[dict]:
        """End the peer; its messages: ``{"topic", "kind", "cdr": bytes}`` in arrival order."""
        Peer.running.discard(self)
        self.proc.stdin.close()
        self.proc.wait(timeout=30)
        self._thread.join(timeout=10)
        if self.proc.returncode != 0:
            pytest.fail(f"the DDS peer exited with {self.proc.returncode}: {self.proc.stderr.read()}")
        return [{**m, "cdr": bytes.fromhex(m["cdr"])} for m in self.lines]


    @classmethod
    def kill_all(cls) -> int:
        """Kill the peers still running (their tests failed before stopping them); how many there were."""
        peers, cls.running = cls.running, set()
        for peer in peers:
            peer.proc.kill()
            peer.proc.wait(timeout=30)
            peer._thread.join(timeout=10)   # the kill closed its output: the reader thread ends
            for pipe in (peer.proc.stdin, peer.proc.stdout, peer.proc.stderr):
                pipe.close()
        return len(peers)


def _peer_main(specs: list[str]) -> None:
    # Plain Cyclone DDS, on purpose: the received bytes are checked by rosbags, not by flowears.
    from cyclonedds._clayer import ddspy_take  # the raw bytes of each sample, undecoded
    from cyclonedds.core import InstanceState, SampleState, ViewState
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    from flowears.blocks.ros.ros2_types import KIND_TYPES  # for the DDS type names only: nothing decodes here

    participant = DomainParticipant(int(os.environ["ROS_DOMAIN_ID"]))
    readers, writers = [], []
    for spec in specs:
        topic, kind = spec.rsplit(":", 1)
        if topic.startswith("+"):
            writers.append(DataWriter(participant, Topic(participant, "rt" + topic[1:], KIND_TYPES[kind])))
            continue
        qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(1000),
                  Policy.Durability.TransientLocal if topic == "/tf_static" else Policy.Durability.Volatile,
                  Policy.DataRepresentation(use_cdrv0_representation=True))
        dds_topic = Topic(participant, "rt" + topic, KIND_TYPES[kind])
        readers.append((topic, kind, DataReader(participant, dds_topic, qos=qos)))
    print(json.dumps({"ready": True}), flush=True)
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    matched: set[str] = set()
    mask = SampleState.Any | ViewState.Any | InstanceState.Any
    drain_until = None
    while drain_until is None or time.monotonic() < drain_until:
        if stop.is_set() and drain_until is None:
            drain_until = time.monotonic() + 0.5
        for topic, kind, reader in readers:
            if topic not in matched and reader.get_subscription_matched_status().current_count > 0:
                matched.add(topic)
                print(json.dumps({"matched": topic}), flush=True)
            for data, info in ddspy_take(reader._ref, mask, 256):
                if info.valid_data:
                    print(json.dumps({"topic": topic, "kind": kind, "cdr": bytes(data).hex()}), flush=True)
        time.sleep(0.005)


def write_bag(path: Path, messages: list[dict], store) -> None:
    """A rosbag2 (sqlite3) of raw CDR messages ``{"topic", "kind", "cdr"}``, as ``ros2 bag record`` keeps them."""
    from rosbags.rosbag2 import Writer

    from flowears.blocks.ros.ros2_types import KIND_TYPES, ros_type_name

    with Writer(path, version=8) as bag:
        connections = {}
        for i, m in enumerate(messages):
            if m["topic"] not in connections:
                connections[m["topic"]] = bag.add_connection(m["topic"], ros_type_name(KIND_TYPES[m["kind"]]),
                                                             typestore=store)
            bag.write(connections[m["topic"]], 1_000_000 * (i + 1), m["cdr"])


def play_bag(env: dict, path: Path, timeout: float = 60) -> subprocess.Popen:
    """``python test_ros2_support.py --play BAG`` in another process: ``ros2 bag play``'s part."""
    return subprocess.Popen([sys.executable, str(Path(__file__)), "--play", str(path), str(timeout)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _play_main(path: str, timeout: float) -> None:
    # Every message of the bag written as its raw CDR, once each topic has a subscriber, as ros2 bag play
    # does with --wait-for-subscribers (here unpaced); then wait until they are acknowledged.
    from cyclonedds._clayer import ddspy_write
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
    from rosbags.rosbag2 import Reader

    from flowears.blocks.ros.ros2_types import KIND_TYPES, ros_type_name

    by_name = {ros_type_name(cls): cls for cls in KIND_TYPES.values()}
    participant = DomainParticipant(int(os.environ["ROS_DOMAIN_ID"]))
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(1000),
              Policy.DataRepresentation(use_cdrv0_representation=True))
    with Reader(path) as bag:
        writers = {c.id: DataWriter(participant, Topic(participant, "rt" + c.topic, by_name[c.msgtype]), qos=qos)
                   for c in bag.connections}
        deadline = time.monotonic() + timeout
        while any(w.get_publication_matched_status().current_count == 0 for w in writers.values()):
            if time.monotonic() > deadline:
                sys.exit("no subscriber")
            time.sleep(0.01)
        count = 0
        for connection, _, raw in bag.messages():
            padded = bytes(raw) + b"\0" * (-len(raw) % 4)   # DDS samples are whole 4-byte words
            ret = ddspy_write(writers[connection.id]._ref, padded)
            if ret < 0:
                sys.exit(f"write failed: {ret}")
            count += 1
        for w in writers.values():
            w.wait_for_acks(duration(seconds=10))
    print(json.dumps({"played": count}), flush=True)


if __name__ == "__main__":
    if sys.argv[1] == "--play":
        _play_main(sys.argv[2], float(sys.argv[3]))
    else:
        _peer_main(sys.argv[1:])
