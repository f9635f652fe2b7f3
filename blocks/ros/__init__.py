"""ROS 1 and ROS 2: audio in and out, tracked sources and per-source audio out (docs/ros.md)."""

from flowears.lazy import lazy_attributes

# a block's module is imported when a graph names the block; rospy or DDS only when a bus opens
_WHERE = {
    "AudioSource": "audio",
    "AudioSink": "audio",
    "TracksSink": "tracks",
    "SourceAudioSink": "separated",
}
__getattr__ = lazy_attributes("flowears.blocks.ros", _WHERE)

__all__ = list(_WHERE)
