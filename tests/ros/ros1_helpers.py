"""The other ROS 1 processes of the tests: a plain rospy listener and a plain rospy audio publisher.

Neither uses flowears: their message classes are built by genpy from the definitions written below
(manyears_ros' and audio_utils' as those packages define them), so a test that passes shows that a
third-party node with its own copy of the messages talks to flowears (rospy connects a subscriber
only when both sides' md5 sums agree).

``python ros1_helpers.py listen OUT.jsonl TOPIC:KIND ...`` subscribes, prints ``connected`` once every
topic has a publisher, writes one JSON line per message (with the md5 of the connection) and exits
when its stdin closes.  ``python ros1_helpers.py publish TOPIC PLAN.json`` publishes the audio
messages a plan lists (stamps, channels, rate, format, which messages and in what order) and exits.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
DEBIAN = "/usr/lib/python3/dist-packages"

HEADER = "uint32 seq\ntime stamp\nstring frame_id\n"
POINT = "float64 x\nfloat64 y\nfloat64 z\n"
SEP = "=" * 80 + "\n"

DEFINITIONS = {
    # manyears_ros' definition, as the issue gives it (md5 001908c0eeb8958ce0b3f7443ad1ff4d)
    "manyears_ros/ManyEarsTrackedAudioSource": (
        "Header header\nuint32 sequence\nSourceInfo[] tracked_sources\n" + SEP + "MSG: std_msgs/Header\n" + HEADER
        + SEP + "MSG: manyears_ros/SourceInfo\nuint32 source_id\ngeometry_msgs/Point source_pos\nfloat32 longitude\n"
        "float32 latitude\nfloat32 source_energy\nfloat32[] separation_data\n" + SEP + "MSG: geometry_msgs/Point\n"
        + POINT),
    "odas_ros/OdasSstArrayStamped": (
        "std_msgs/Header header\nodas_ros/OdasSst[] sources\n" + SEP + "MSG: std_msgs/Header\n" + HEADER + SEP
        + "MSG: odas_ros/OdasSst\nint64 id\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 activity\n"),
    # introlab audio_utils' msg/AudioFrame.msg
    "audio_utils/AudioFrame": (
        "std_msgs/Header header\nstring format\nuint32 channel_count\nuint32 sampling_frequency\n"
        "uint32 frame_sample_count\nuint8[] data\n" + SEP + "MSG: std_msgs/Header\n" + HEADER),
    "flowears_msgs/SourceAudioFrame": (
        "std_msgs/Header header\nuint32 source_id\nstring format\nuint32 channel_count\nuint32 sampling_frequency\n"
        "uint32 frame_sample_count\nuint8[] data\n" + SEP + "MSG: std_msgs/Header\n" + HEADER),
}


# ------------------------------------------------------------------- the tests' side
def missing_ros1() -> str:
    """Why ROS 1 cannot run here, or ``""``."""
    if shutil.which("roscore") is None:
        return "roscore is not installed (apt-get install ros-core; ../shared/environment.md)"
    if shutil.which("rosbag") is None:
        return "rosbag is not installed (apt-get install python3-rosbag)"
    if not os.path.isfile(os.path.join(DEBIAN, "rospy", "__init__.py")):
        return "rospy is not installed (apt-get install python3-rospy)"
    return ""


def require_ros1() -> None:
    """Skip, or fail under ``FLOWEARS_REQUIRE_ROS=1``, when ROS 1 is missing."""
    why = missing_ros1()
    if why:
        if os.environ.get("FLOWEARS_REQUIRE_ROS", "") not in ("", "0"):
            _pytest().fail(f"FLOWEARS_REQUIRE_ROS is set but {why}")
        _pytest().skip(why)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def master_up(uri: str) -> bool:
    import xmlrpc.client

    try:
        return xmlrpc.client.ServerProxy(uri).getPid("/test")[0] == 1
    except OSError:
        return False


def flowears(*args: str, env: dict[str, str], cwd: Path, **kw) -> subprocess.Popen:
    """``flowears ARGS`` in another process (its own ROS node), output captured."""
    return subprocess.Popen([sys.executable, "-m", "flowears.cli", *args], env=env, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def helper(*args: str, env: dict[str, str], cwd: Path) -> subprocess.Popen:
    """``ros1_helpers.py ARGS`` in another process, stdin a pipe (closing it ends a listener)."""
    return subprocess.Popen([sys.executable, str(HERE / "ros1_helpers.py"), *args], env=env, cwd=cwd,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_line(proc: subprocess.Popen, want: str, timeout: float = 30.0) -> list[str]:
    """Read ``proc``'s stdout until a line starting with ``want``; the lines read."""
    lines = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.strip())
        if line.startswith(want):
            return lines
    proc.kill()
    raise AssertionError(f"no {want!r} from {proc.args}: {lines} {proc.stderr.read()[-2000:]}")


def _pytest():
    import pytest

    return pytest


# ------------------------------------------------------------------- the other processes
def _ros() -> None:
    if "/usr/lib/python3/dist-packages" not in sys.path:
        sys.path.append("/usr/lib/python3/dist-packages")


def message_class(ros_type: str) -> type:
    """A genpy class of ``ros_type``: from :data:`DEFINITIONS`, else the system's package."""
    _ros()
    if ros_type in DEFINITIONS:
        import genpy.dynamic

        return genpy.dynamic.generate_dynamic(ros_type, DEFINITIONS[ros_type])[ros_type]
    import importlib

    pkg, name = ros_type.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def ramp(n0: int, n: int, channels: int) -> np.ndarray:
    """``(n, channels)`` float32 test signal from timeline sample ``n0``: each sample tells its place."""
    i = np.arange(n0, n0 + n)[:, None]
    c = np.arange(channels)[None, :]
    return (((i * 7 + c * 131) % 2000) / 2000.0 - 0.5).astype(np.float32)


def _header(h) -> dict:
    return {"stamp_ns": h.stamp.to_nsec(), "frame_id": h.frame_id, "seq": h.seq}


def _as_dict(msg, kind: str) -> dict:
    if kind == "manyears":
        return {"header": _header(msg.header), "sequence": msg.sequence, "tracked_sources": [
            {"source_id": s.source_id, "x": s.source_pos.x, "y": s.source_pos.y, "z": s.source_pos.z,
             "longitude": s.longitude, "latitude": s.latitude, "source_energy": s.source_energy,
             "separation_data": list(s.separation_data)} for s in msg.tracked_sources]}
    if kind == "odas":
        return {"header": _header(msg.header), "sources": [
            {"id": s.id, "x": s.x, "y": s.y, "z": s.z, "activity": s.activity} for s in msg.sources]}
    if kind == "audio":
        return {"header": _header(msg.header), "format": msg.format, "channel_count": msg.channel_count,
                "sampling_frequency": msg.sampling_frequency, "data": np.frombuffer(msg.data, "<f4").tolist()}
    if kind == "source_audio":
        return {"header": _header(msg.header), "source_id": msg.source_id, "format": msg.format,
                "channel_count": msg.channel_count, "sampling_frequency": msg.sampling_frequency,
                "data": np.frombuffer(msg.data, "<f4").tolist()}
    if kind == "pose":
        p, q = msg.pose.position, msg.pose.orientation
        return {"header": _header(msg.header), "position": [p.x, p.y, p.z], "orientation": [q.x, q.y, q.z, q.w]}
    if kind == "tf":
        return {"transforms": [{"parent": t.header.frame_id, "child": t.child_frame_id,
                                "translation": [t.transform.translation.x, t.transform.translation.y,
                                                t.transform.translation.z]} for t in msg.transforms]}
    raise ValueError(kind)


TYPES = {"audio": "audio_utils/AudioFrame",
         "manyears": "manyears_ros/ManyEarsTrackedAudioSource", "odas": "odas_ros/OdasSstArrayStamped",
         "source_audio": "flowears_msgs/SourceAudioFrame", "pose": "geometry_msgs/PoseStamped",
         "tf": "tf2_msgs/TFMessage"}


def listen(out_path: str, specs: list[str]) -> None:
    _ros()
    import rospy

    rospy.init_node("test_listener", anonymous=True, disable_signals=True)
    lock = threading.Lock()
    out = open(out_path, "w")

    def callback(msg, topic_kind):
        topic, kind = topic_kind
        line = {"topic": topic, "kind": kind, "md5": msg._connection_header.get("md5sum"),
                "type": msg._connection_header.get("type"), "msg": _as_dict(msg, kind)}
        with lock:
            out.write(json.dumps(line) + "\n")

    subs, optional = [], []
    for spec in specs:
        topic, _, kind = spec.rpartition(":")
        if kind.endswith("?"):           # a topic that may never get a publisher: not waited for
            kind = kind[:-1]
            optional.append(len(subs))
        cls = message_class(TYPES[kind])
        subs.append(rospy.Subscriber(topic, cls, callback, callback_args=(topic, kind), queue_size=None,
                                     buff_size=1 << 24))
    print(f"md5 {' '.join(s.data_class._md5sum for s in subs)}", flush=True)
    while not all(s.get_num_connections() > 0 for i, s in enumerate(subs) if i not in optional):
        time.sleep(0.05)
    print("connected", flush=True)
    sys.stdin.read()             # until the test closes our stdin
    time.sleep(0.2)
    with lock:
        out.close()
    rospy.signal_shutdown("test over")


def publish(topic: str, plan_path: str) -> None:
    """Publish the plan's messages: ``{"channels", "rate", "format", "length", "t0_ns", "order": [k...],
    "jitter_ns": {k: ns}, "interval": s}``; message ``k`` holds timeline samples ``k*length ..`` of :func:`ramp`."""
    _ros()
    import rospy

    plan = json.load(open(plan_path))
    cls = message_class("audio_utils/AudioFrame")
    rospy.init_node("test_publisher", anonymous=True, disable_signals=True)
    pub = rospy.Publisher(topic, cls, queue_size=None)
    deadline = time.monotonic() + 30
    while pub.get_num_connections() < 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    c, rate, length = plan["channels"], plan["rate"], plan["length"]
    dtype = {"float": "<f4", "signed_16": "<i2"}[plan.get("format", "float")]
    for k in plan["order"]:
        x = ramp(k * length, length, c)
        data = (x if dtype == "<f4" else np.rint(x * 32768).astype("<i2")).astype(dtype).tobytes()
        msg = cls()
        stamp = plan["t0_ns"] + round(k * length * 1e9 / rate) + plan.get("jitter_ns", {}).get(str(k), 0)
        msg.header.stamp = rospy.Time(stamp // 10**9, stamp % 10**9)
        msg.format, msg.channel_count = plan.get("format", "float"), c
        msg.sampling_frequency = plan.get("msg_rate", rate)      # a lying rate, for the bad-input tests
        msg.frame_sample_count, msg.data = length, data
        pub.publish(msg)
        time.sleep(plan.get("interval", 0.0))
    print("published", flush=True)
    time.sleep(0.3)
    rospy.signal_shutdown("done")


if __name__ == "__main__":
    if sys.argv[1] == "listen":
        listen(sys.argv[2], sys.argv[3:])
    else:
        publish(sys.argv[2], sys.argv[3])
