"""What every ros block declares once: which ROS, the node's name, how long to wait for the bus."""

from __future__ import annotations

from typing import Any

from flowears.block import BlockError
from flowears.blocks.ros.bus import GENERATIONS, Bus, BusUnavailable, open_bus
from flowears.groups import Group
from flowears.params import Param


class RosNode(Group):
    """The ROS node a block joins: one graph file serves ROS 1 and ROS 2 through ``generation``."""

    generation = Param(str, default="ros1", choices=tuple(GENERATIONS),
                       doc="ros1 (rospy and a roscore at ROS_MASTER_URI) or ros2 (DDS, ROS_DOMAIN_ID)")
    node = Param(str, default="flowears", doc="node name (ROS 1: one node per process, the first block's name)")
    connect_timeout = Param(float, default=10.0, gt=0, unit="s",
                            doc="how long to retry the ROS master (ROS 1) or DDS discovery (ROS 2) before failing")


def open_node(block: Any) -> Bus:
    """The block's :class:`~flowears.blocks.ros.bus.Bus`, its failures as :class:`BlockError` (shown to the user)."""
    try:
        return open_bus(block.generation, block.node, block.connect_timeout)
    except BusUnavailable as exc:
        raise BlockError(str(exc)) from None
    except ImportError as exc:
        raise BlockError(f"{block.generation}: {exc}") from None


def stamp_ns(seconds: float) -> int:
    """Nanoseconds of a time in seconds, rounded (stamps are integers so no generation rounds a float)."""
    return int(round(seconds * 1e9))
