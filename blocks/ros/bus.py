"""One interface to ROS 1 and ROS 2: topics carry plain dictionaries of a known *kind*.

The ``ros`` blocks build and read messages as nested dictionaries whose keys are the ROS message's
field names; a :class:`Bus` (``ros1.Ros1Bus`` on rospy and a ``roscore``, ``ros2.Ros2Bus`` on
Cyclone DDS) turns them into its generation's message types and back.  So the blocks hold no
generation-specific code, and each generation's encoding is tested against that generation's own
tools.

Kinds and their message types (ROS 1 name; ROS 2 name):

``audio``
    ``audio_utils/AudioFrame``; ``audio_utils_msgs/msg/AudioFrame`` (introlab's audio_utils, as
    odas_ros uses): ``header``, ``format`` (``"signed_16"``, ``"signed_32"``, ``"float"``...),
    ``channel_count``, ``sampling_frequency``, ``frame_sample_count``, ``data`` (``bytes``,
    interleaved, little endian).
``source_audio``
    ``flowears_msgs/SourceAudioFrame``; ``flowears_msgs/msg/SourceAudioFrame``: ``header``,
    ``source_id`` (uint32) and the ``audio`` fields above after it (one channel).
``manyears_tracked``
    ``manyears_ros/ManyEarsTrackedAudioSource`` (md5 001908c0eeb8958ce0b3f7443ad1ff4d);
    ``manyears_ros/msg/ManyEarsTrackedAudioSource``: ``header``, ``sequence``, ``tracked_sources``
    (list of ``source_id``, ``source_pos`` {x, y, z}, ``longitude``, ``latitude`` (degrees),
    ``source_energy``, ``separation_data`` (float32 array)).
``odas_sst``
    ``odas_ros/OdasSstArrayStamped``; ``odas_ros_msgs/msg/OdasSstArrayStamped``: ``header``,
    ``sources`` (list of ``id``, ``x``, ``y``, ``z``, ``activity``).
``pose``
    ``geometry_msgs/PoseStamped``; ``geometry_msgs/msg/PoseStamped``.
``tf``
    ``tf2_msgs/TFMessage``; ``tf2_msgs/msg/TFMessage``: ``transforms`` (list of
    ``geometry_msgs/TransformStamped`` dictionaries).  Published latched (ROS 1) or transient local
    (ROS 2) on ``/tf_static``.

Every ``header`` is ``{"stamp_ns": int, "frame_id": str}``: nanoseconds since the epoch (or since the
stream's start for file inputs), so no generation rounds a float.  ROS 1's ``seq`` is the bus's to
fill.  Bulk arrays (``data``, ``separation_data``) may be given as numpy arrays or bytes.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Literal

Kind = Literal["audio", "source_audio", "manyears_tracked", "odas_sst", "pose", "tf"]
KINDS: tuple[str, ...] = ("audio", "source_audio", "manyears_tracked", "odas_sst", "pose", "tf")
GENERATIONS = {"ros1": "flowears.blocks.ros.ros1:Ros1Bus", "ros2": "flowears.blocks.ros.ros2:Ros2Bus"}

Message = dict
Publish = Callable[[Message], None]


class BusUnavailable(RuntimeError):
    """No ROS master (ROS 1) or no DDS peer (ROS 2) answered within the time allowed.

    The message says what was tried (the master's URI, the DDS domain) and what would fix it.
    """


class Bus(ABC):
    """A node on one ROS generation's message bus.

    Parameters
    ----------
    node_name : str
        The node's name (ROS 1) or the participant's (ROS 2), without a leading slash.
    connect_timeout : float
        Seconds to keep retrying the master or the discovery before :class:`BusUnavailable`.
    """

    generation: str

    @abstractmethod
    def __init__(self, node_name: str, connect_timeout: float) -> None: ...

    @abstractmethod
    def publisher(self, topic: str, kind: Kind, *, latched: bool = False, depth: int = 100) -> Publish:
        """A function that publishes one message dictionary of ``kind`` on ``topic``."""

    @abstractmethod
    def subscribe(self, topic: str, kind: Kind, callback: Callable[[Message], None], *,
                  depth: int = 100) -> None:
        """Call ``callback`` with each message received on ``topic``, as a dictionary of ``kind``.

        Called from the bus's own thread; the callback must only queue the message.
        """

    @abstractmethod
    def close(self) -> None:
        """Flush what was published and leave the bus (idempotent)."""


def open_bus(generation: str, node_name: str, connect_timeout: float = 10.0) -> Bus:
    """The :class:`Bus` of ``generation`` (``"ros1"`` or ``"ros2"``), its module imported on first use."""
    try:
        where = GENERATIONS[generation]
    except KeyError:
        raise ValueError(f"unknown ROS generation {generation!r}: choose one of {sorted(GENERATIONS)}") from None
    module, _, name = where.partition(":")
    cls = getattr(importlib.import_module(module), name)
    return cls(node_name, connect_timeout)
