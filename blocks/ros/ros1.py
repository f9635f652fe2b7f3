"""ROS 1: the :class:`~flowears.blocks.ros.bus.Bus` on rospy and a ``roscore``.

rospy allows one node per process, initialised once and never again after a shutdown: every
:class:`Ros1Bus` of a process shares that node (the first one's name), and closing a bus only
unregisters its own publishers and subscribers.  Publishing is synchronous (rospy's ``queue_size=None``):
when ``publish`` returns the message is in every subscriber's socket, so a run that ends (or is
interrupted) loses nothing it published.
"""

from __future__ import annotations

import atexit
import os
import signal
import threading
import time
import warnings
import xmlrpc.client
from collections.abc import Callable
from typing import Any

import numpy as np

from flowears.blocks.ros.bus import Bus, BusUnavailable, Kind, Message, Publish
from flowears.blocks.ros.ros1_msgs import import_ros1, message_class

TYPES: dict[str, str] = {
    "audio": "audio_utils/AudioFrame",
    "source_audio": "flowears_msgs/SourceAudioFrame",
    "manyears_tracked": "manyears_ros/ManyEarsTrackedAudioSource",
    "odas_sst": "odas_ros/OdasSstArrayStamped",
    "pose": "geometry_msgs/PoseStamped",
    "tf": "tf2_msgs/TFMessage",
}
BULK_FLOAT = {"float32[]": np.float32, "float64[]": np.float64}
RECEIVE_BUFFER = 1 << 24      # rospy's TCP read size for a subscription: whole audio messages at once
DEFAULT_MASTER = "http://localhost:11311"

_node_lock = threading.Lock()
_node: dict[str, Any] = {}    # the process's one rospy node: {"name": ..., "master": ...}
_open = [0]                   # buses not closed yet
_exiting = [False]            # the interpreter is exiting (rospy shuts down then too)


def master_uri() -> str:
    """``ROS_MASTER_URI``, or ROS's default."""
    return os.environ.get("ROS_MASTER_URI") or DEFAULT_MASTER


class _Timeout(xmlrpc.client.Transport):
    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds

    def make_connection(self, host: Any) -> Any:
        conn = super().make_connection(host)
        conn.timeout = self.seconds
        return conn


def wait_for_master(uri: str, timeout: float, caller: str = "/flowears") -> None:
    """Return once the master at ``uri`` answers, retrying for ``timeout`` seconds.

    rospy's own ``init_node`` retries forever without saying so; this says what was tried.

    Raises
    ------
    BusUnavailable
        Nothing answered at ``uri`` in time (the message names it and the usual fixes).
    """
    deadline = time.monotonic() + timeout
    attempts, last = 0, ""
    while True:
        attempts += 1
        try:
            proxy = xmlrpc.client.ServerProxy(uri, transport=_Timeout(min(2.0, max(timeout, 0.2))))
            code, _, _ = proxy.getPid(caller)
            if code == 1:
                return
            last = f"it answered with code {code}"
        except (OSError, xmlrpc.client.Error, ValueError) as exc:
            last = f"{type(exc).__name__}: {exc}"
        if time.monotonic() >= deadline:
            raise BusUnavailable(
                f"no ROS master at {uri} ({attempts} attempts over {timeout:g} s; last: {last}). Start one "
                f"(roscore), or set ROS_MASTER_URI to the robot's (export ROS_MASTER_URI=http://ROBOT:11311) "
                f"and ROS_IP or ROS_HOSTNAME to an address the other machines reach; the ros blocks' "
                f"connect_timeout sets how long to wait")
        time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))


def _init_node(node_name: str, timeout: float) -> None:
    import_ros1()
    import rospy

    with _node_lock:
        uri = master_uri()
        if _node:
            if _node["master"] != uri:
                raise BusUnavailable(f"this process's ROS node is on the master {_node['master']}; it cannot "
                                     f"join {uri} too (rospy allows one node per process)")
            return
        wait_for_master(uri, timeout, f"/{node_name}")
        # flowears handles SIGINT and SIGTERM itself (every output closed): rospy must not take them
        rospy.init_node(node_name, anonymous=False, disable_signals=True)
        rospy.on_shutdown(_shut_down_from_outside)
        atexit.register(_exiting.__setitem__, 0, True)   # runs before rospy's own exit hook (last in, first out)
        _node.update(name=rospy.get_name(), master=uri)


def _shut_down_from_outside() -> None:
    # rosnode kill, or a node started elsewhere with our name, shuts rospy down: the run then stops as on
    # SIGTERM (every output closed) instead of going on with a dead node; at the process's normal exit
    # every bus is closed already and this does nothing
    if _open[0] > 0 and not _exiting[0]:
        os.kill(os.getpid(), signal.SIGTERM)


class Ros1Bus(Bus):
    """A :class:`~flowears.blocks.ros.bus.Bus` on rospy (see the module's docstring for the shared node).

    Parameters
    ----------
    node_name : str
        Name of the process's node (the first bus of the process names it).
    connect_timeout : float
        Seconds to wait for the master at ``ROS_MASTER_URI``.
    """

    generation = "ros1"

    def __init__(self, node_name: str, connect_timeout: float) -> None:
        _init_node(node_name, connect_timeout)
        self.node = _node["name"]
        self._handles: list[Any] = []
        self._closed = False
        _open[0] += 1

    def publisher(self, topic: str, kind: Kind, *, latched: bool = False, depth: int = 100) -> Publish:
        import rospy

        cls = message_class(TYPES[kind])
        with warnings.catch_warnings():  # queue_size=None on purpose: synchronous, see the module's docstring
            warnings.simplefilter("ignore", SyntaxWarning)
            pub = rospy.Publisher(topic, cls, latch=latched, queue_size=None)
        self._handles.append(pub)

        def publish(message: Message) -> None:
            pub.publish(to_msg(cls, message))

        publish.connections = pub.get_num_connections  # type: ignore[attr-defined]
        return publish

    def subscribe(self, topic: str, kind: Kind, callback: Callable[[Message], None], *,
                  depth: int = 100) -> None:
        import rospy

        cls = message_class(TYPES[kind])
        self.check_topic_type(topic, cls)

        def receive(msg: Any) -> None:
            callback(from_msg(msg))

        # queue_size None: rospy keeps every message read (our callback only queues it)
        self._handles.append(rospy.Subscriber(topic, cls, receive, queue_size=None, buff_size=RECEIVE_BUFFER))

    def check_topic_type(self, topic: str, cls: type) -> None:
        """Raise ``ValueError`` when ``topic`` is already published with another message type."""
        import rosgraph
        import rospy

        resolved = rospy.resolve_name(topic)
        try:
            types = dict(rosgraph.Master(self.node).getTopicTypes())
        except Exception:  # the master is checked at start; a hiccup here must not stop the run
            return
        seen = types.get(resolved)
        if seen and seen != "*" and seen != cls._type:
            raise ValueError(f"topic {resolved} carries {seen} messages, not {cls._type} (md5 {cls._md5sum}); "
                             f"the master keeps a topic's type until it restarts")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        _open[0] -= 1
        for handle in self._handles:
            try:
                handle.unregister()
            except Exception:  # rospy may be shutting down with the process: nothing left to release
                pass
        self._handles = []


# ------------------------------------------------------------------------------ dictionaries <-> genpy
def _stamp(stamp_ns: int) -> Any:
    import rospy

    secs, nsecs = divmod(int(stamp_ns), 1_000_000_000)
    return rospy.Time(secs, nsecs)


def to_msg(cls: type, d: Message) -> Any:
    """A genpy message of ``cls`` from its dictionary (see :mod:`flowears.blocks.ros.bus`)."""
    msg = cls()
    for slot, slot_type in zip(cls.__slots__, cls._slot_types):
        if slot not in d:
            continue
        value = d[slot]
        if slot_type == "std_msgs/Header":
            msg.header.stamp = _stamp(value.get("stamp_ns", 0))
            msg.header.frame_id = value.get("frame_id", "")
        elif slot_type.endswith("[]") and "/" in slot_type:
            item = message_class(slot_type[:-2])
            setattr(msg, slot, [to_msg(item, v) for v in value])
        elif "/" in slot_type:
            setattr(msg, slot, to_msg(type(getattr(msg, slot)), value))
        elif slot_type == "uint8[]":
            setattr(msg, slot, value.tobytes() if isinstance(value, np.ndarray) else bytes(value))
        elif slot_type in BULK_FLOAT:
            setattr(msg, slot, np.asarray(value, BULK_FLOAT[slot_type]).tolist())
        else:
            setattr(msg, slot, value)
    return msg


def from_msg(msg: Any) -> Message:
    """The dictionary of a genpy message; ``uint8[]`` stay bytes, float arrays become NumPy arrays."""
    out: Message = {}
    for slot, slot_type in zip(msg.__slots__, msg._slot_types):
        value = getattr(msg, slot)
        if slot_type == "std_msgs/Header":
            out[slot] = {"stamp_ns": int(value.stamp.to_nsec()), "frame_id": value.frame_id, "seq": int(value.seq)}
        elif slot_type.endswith("[]") and "/" in slot_type:
            out[slot] = [from_msg(v) for v in value]
        elif "/" in slot_type:
            out[slot] = from_msg(value)
        elif slot_type == "uint8[]":
            out[slot] = bytes(value)
        elif slot_type in BULK_FLOAT:
            out[slot] = np.asarray(value, BULK_FLOAT[slot_type])
        else:
            out[slot] = value
    return out

