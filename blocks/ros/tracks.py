"""Tracked sources out on ROS: manyears_ros' message, an odas_ros-style one, a pose per source, the array's frame.

Every frame publishes one ``manyears_ros/ManyEarsTrackedAudioSource`` (md5
001908c0eeb8958ce0b3f7443ad1ff4d, so manyears_ros' subscribers work unchanged) and one
``odas_ros/OdasSstArrayStamped``, empty lists included (no source is news too), with
``sequence`` the frame's index and the stamp of the analysis frame's centre on the audio's time:
the same frame and time as the run's ``tracks.jsonl`` lines.  Each tracked source also gets a
``geometry_msgs/PoseStamped`` on its own topic for rviz, and the array's frame is a static transform
from ``parent_frame`` on ``/tf_static``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from flowears.block import Block, RunContext
from flowears.blocks.ros.node import RosNode, open_node
from flowears.blocks.ros.stamps import STAMP_CLOCKS, FrameStamps, Stamps
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Tracks


def quaternion_towards(x: float, y: float, z: float) -> dict[str, float]:
    """The rotation that turns the x axis onto the unit vector ``(x, y, z)`` (rviz draws poses along x)."""
    w = 1.0 + x
    if w < 1e-9:                      # straight back: half a turn about z
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    q = np.array([0.0, -z, y, w])     # axis x × d, angle acos(x): normalised below
    q /= np.linalg.norm(q)
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def quaternion_rpy(roll: float, pitch: float, yaw: float) -> dict[str, float]:
    """The rotation of roll, pitch, yaw (radians; about x, then y, then z of the parent, as ROS's RPY)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return {"x": sr * cp * cy - cr * sp * sy, "y": cr * sp * cy + sr * cp * sy,
            "z": cr * cp * sy - sr * sp * cy, "w": cr * cp * cy + sr * sp * sy}


def frame_messages(frame: np.ndarray, sequence: int, header: dict) -> tuple[dict, dict]:
    """The manyears_ros and odas_ros messages of one frame of tracks.

    Parameters
    ----------
    frame : numpy.ndarray
        ``(S, 5)``: id (-1 empty), x, y, z (unit vector, array frame), activity.
    sequence : int
        The frame's index.
    header : dict
        ``{"stamp_ns", "frame_id"}``.
    """
    manyears, odas = [], []
    for sid, x, y, z, activity in frame.tolist():
        if sid < 0:
            continue
        manyears.append({"source_id": int(sid), "source_pos": {"x": x, "y": y, "z": z},
                         "longitude": math.degrees(math.atan2(y, x)),
                         "latitude": math.degrees(math.asin(max(-1.0, min(1.0, z)))),
                         "source_energy": activity, "separation_data": np.zeros(0, np.float32)})
        odas.append({"id": int(sid), "x": x, "y": y, "z": z, "activity": activity})
    return ({"header": header, "sequence": int(sequence), "tracked_sources": manyears},
            {"header": header, "sources": odas})


class TracksSink(Block):
    """Publishes tracked sources: manyears_ros' and odas_ros' messages, a pose per source, the array's frame.

    ``longitude`` and ``latitude`` are the azimuth and elevation in degrees, ``source_energy`` and
    odas' ``activity`` the track's activity; ``separation_data`` is empty (the audio goes out per
    source through ``ros.SourceAudioSink``).  A topic left empty is not published.
    """

    cost = 0.3

    tracks = In(Tracks("S"))
    stamps = In(Stamps(), optional=True, doc="the ros source's stamps: headers on the audio's time")
    ros = Uses(RosNode)
    manyears_topic = Param(str, default="manyears/tracked_sources",
                           doc="manyears_ros/ManyEarsTrackedAudioSource topic ('' for none)")
    odas_topic = Param(str, default="odas/sst", doc="odas_ros/OdasSstArrayStamped topic ('' for none)")
    pose_topic = Param(str, default="sources/source_{id}/pose",
                       doc="geometry_msgs/PoseStamped topic of each source, {id} its track id ('' for none)")
    pose_distance = Param(float, default=1.0, gt=0, unit="m", doc="distance of the poses from the array's origin")
    frame_id = Param(str, default="mic_array", doc="the array's frame (headers, poses, the static transform)")
    parent_frame = Param(str, default="base_link", doc="the frame the array is mounted in ('' for no transform)")
    mount = Param(list[float], default=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                  names=("x", "y", "z", "roll", "pitch", "yaw"),
                  doc="the array's pose in parent_frame: metres, then degrees (about x, y, z)")
    stamps_clock = Param(str, default="wall", choices=STAMP_CLOCKS,
                         doc="stamps without a stamps input: wall clock (live) or 0 at the start (files)")

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        meta = ctx.inputs["tracks"]
        hop = int(meta.hop or 1)
        n = meta.frame_length or hop
        self._stamps = FrameStamps(self.stamps_clock, float(meta.sample_rate), hop, hop - n / 2 - meta.delay)
        self._bus = open_node(self)
        self._manyears = self._bus.publisher(self.manyears_topic, "manyears_tracked") if self.manyears_topic else None
        self._odas = self._bus.publisher(self.odas_topic, "odas_sst") if self.odas_topic else None
        self._poses: dict[int, Any] = {}
        self._published = 0
        if self.parent_frame:
            self._publish_static()

    def _publish_static(self) -> None:
        x, y, z, roll, pitch, yaw = self.mount
        tf = self._bus.publisher("/tf_static", "tf", latched=True, depth=1)
        tf({"transforms": [{
            "header": {"stamp_ns": time.time_ns(), "frame_id": self.parent_frame},
            "child_frame_id": self.frame_id,
            "transform": {"translation": {"x": x, "y": y, "z": z},
                          "rotation": quaternion_rpy(*(math.radians(a) for a in (roll, pitch, yaw)))},
        }]})

    def _pose(self, sid: int) -> Any:
        pub = self._poses.get(sid)
        if pub is None:
            pub = self._poses[sid] = self._bus.publisher(self.pose_topic.replace("{id}", str(sid)), "pose")
        return pub

    def process(self, tracks: np.ndarray, stamps: np.ndarray | None = None) -> dict:
        t = tracks.shape[0]
        first = self._stamps.frame
        for i, stamp in enumerate(self._stamps.take(t, stamps, time.time_ns())):
            header = {"stamp_ns": stamp, "frame_id": self.frame_id}
            manyears, odas = frame_messages(tracks[i], first + i, header)
            if self._manyears is not None:
                self._manyears(manyears)
            if self._odas is not None:
                self._odas(odas)
            if self.pose_topic:
                for src in odas["sources"]:
                    d = self.pose_distance
                    self._pose(src["id"])({"header": header, "pose": {
                        "position": {"x": src["x"] * d, "y": src["y"] * d, "z": src["z"] * d},
                        "orientation": quaternion_towards(src["x"], src["y"], src["z"])}})
            self._published += 1
        return {}

    def status(self) -> dict[str, Any]:
        """Frames published (it also keeps the run in one process, beside its bus)."""
        return {"published_frames": getattr(self, "_published", 0), "latency": 0.0, "buffer_fill": 0.0,
                "events": []}

    def stop(self) -> None:
        bus, self._bus = getattr(self, "_bus", None), None
        if bus is not None:
            bus.close()
