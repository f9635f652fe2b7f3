"""The ROS 2 message types of the bus's kinds, as Cyclone DDS IDL structs, and their dictionaries.

Each struct carries the DDS type name rosidl gives it (``pkg::msg::dds_::Name_``) and its fields in
the ``.msg`` order with the ``.msg`` types, so a struct's CDR (XCDR1, little endian) is the bytes a
ROS 2 node writes; ``tests/ros/test_ros2_types.py`` compares them with ``rosbags``.  ``to_idl`` and
``from_idl`` turn the bus's dictionaries (``bus.py``) into structs and back.

``uint8[]`` (``data``) is ``sequence<uint8>`` (the XTypes type information cyclonedds sends needs
it); its CDR is then written and read as one ``bytes`` (``_bytes_on_the_wire``): the same bytes as
one integer per byte, 20 times faster to write and 6 times to read.
"""

# No ``from __future__ import annotations``: cyclonedds reads the field types from the live
# annotations when a struct is first serialized.
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t

NS_PER_S = 1_000_000_000


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """``builtin_interfaces/msg/Time``."""

    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    """``std_msgs/msg/Header`` (ROS 2: no ``seq``)."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class AudioFrame(IdlStruct, typename="audio_utils_msgs::msg::dds_::AudioFrame_"):
    """``audio_utils_msgs/msg/AudioFrame``: interleaved little-endian samples."""

    header: Header = field(default_factory=Header)
    format: str = ""
    channel_count: t.uint32 = 0
    sampling_frequency: t.uint32 = 0
    frame_sample_count: t.uint32 = 0
    data: t.sequence[t.uint8] = field(default_factory=list)


@dataclass
class SourceAudioFrame(IdlStruct, typename="flowears_msgs::msg::dds_::SourceAudioFrame_"):
    """``flowears_msgs/msg/SourceAudioFrame``: one source's audio, with its track id."""

    header: Header = field(default_factory=Header)
    source_id: t.uint32 = 0
    format: str = ""
    channel_count: t.uint32 = 0
    sampling_frequency: t.uint32 = 0
    frame_sample_count: t.uint32 = 0
    data: t.sequence[t.uint8] = field(default_factory=list)


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    """``geometry_msgs/msg/Point``."""

    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    """``geometry_msgs/msg/Vector3``."""

    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    """``geometry_msgs/msg/Quaternion`` (ROS 2's default is the identity, ``w = 1``)."""

    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class SourceInfo(IdlStruct, typename="manyears_ros::msg::dds_::SourceInfo_"):
    """``manyears_ros/msg/SourceInfo``: one tracked source (angles in degrees)."""

    source_id: t.uint32 = 0
    source_pos: Point = field(default_factory=Point)
    longitude: t.float32 = 0.0
    latitude: t.float32 = 0.0
    source_energy: t.float32 = 0.0
    separation_data: t.sequence[t.float32] = field(default_factory=list)


@dataclass
class ManyEarsTrackedAudioSource(IdlStruct, typename="manyears_ros::msg::dds_::ManyEarsTrackedAudioSource_"):
    """``manyears_ros/msg/ManyEarsTrackedAudioSource``."""

    header: Header = field(default_factory=Header)
    sequence: t.uint32 = 0
    tracked_sources: t.sequence[SourceInfo] = field(default_factory=list)


@dataclass
class OdasSst(IdlStruct, typename="odas_ros_msgs::msg::dds_::OdasSst_"):
    """``odas_ros_msgs/msg/OdasSst``: one tracked source as ODAS gives it (a unit vector)."""

    id: t.int64 = 0
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    activity: t.float64 = 0.0


@dataclass
class OdasSstArrayStamped(IdlStruct, typename="odas_ros_msgs::msg::dds_::OdasSstArrayStamped_"):
    """``odas_ros_msgs/msg/OdasSstArrayStamped``."""

    header: Header = field(default_factory=Header)
    sources: t.sequence[OdasSst] = field(default_factory=list)


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    """``geometry_msgs/msg/Pose``."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    """``geometry_msgs/msg/PoseStamped``."""

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    """``geometry_msgs/msg/Transform``."""

    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    """``geometry_msgs/msg/TransformStamped``."""

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    """``tf2_msgs/msg/TFMessage``."""

    transforms: t.sequence[TransformStamped] = field(default_factory=list)


def _bytes_on_the_wire(cls: type[IdlStruct], name: str) -> None:
    """Serialize ``cls``'s ``sequence<uint8>`` field ``name`` from and to ``bytes`` in one copy.

    cyclonedds packs a ``sequence<uint8>`` one Python integer at a time (0.5 ms for an 8-channel hop
    of float audio); its machine for ``bytes`` writes the same CDR (a uint32 length, then the bytes)
    at once.  This reaches into cyclonedds' serializer, so it is skipped when its internals differ
    (the result is the same bytes, only slower); the rosbags tests check the bytes either way.
    """
    try:
        from cyclonedds.idl._machinery import BytesMachine, PlainCdrV2SequenceOfPrimitiveMachine

        cls.__idl__.populate()
        machines = cls.__idl__.v1_machine.members_machines
        if isinstance(machines[name], PlainCdrV2SequenceOfPrimitiveMachine):
            machines[name] = BytesMachine()
    except (ImportError, AttributeError, KeyError):
        pass


for _cls in (AudioFrame, SourceAudioFrame):
    _bytes_on_the_wire(_cls, "data")

#: Each kind's struct (``ros_type_name`` gives its ROS 2 name, as ``ros2 topic info`` shows it).
KIND_TYPES: dict[str, type[IdlStruct]] = {
    "audio": AudioFrame,
    "source_audio": SourceAudioFrame,
    "manyears_tracked": ManyEarsTrackedAudioSource,
    "odas_sst": OdasSstArrayStamped,
    "pose": PoseStamped,
    "tf": TFMessage,
}


#: Each kind's RIHS01 type hash (REP 2011) as ROS 2 Iron and later compute it from the definition:
#: their middlewares put ``typehash=<hash>;`` in every endpoint's user data, and ``ros2 topic info -v``
#: and rosbag2 read it from there.  ``tests/ros/test_ros2_types.py`` recomputes each with rosbags.
TYPE_HASHES: dict[str, str] = {
    "audio": "RIHS01_6387433d3f05359ca98ae5fac6f7e783e869d0e4599610abec162d98a583dbb0",
    "source_audio": "RIHS01_344577cbb0296d521a7549578d6f5ba7ba140fd7a7e986426494982c5fb9b34b",
    "manyears_tracked": "RIHS01_988e6967874db22213fcbf03d9e0b6db7b725b565ff5aa9299a37cdfa3721239",
    "odas_sst": "RIHS01_578d8fb237e589b9ca488a1ed95e95326c06f6d9e1eb7a911c7272174e7486fd",
    "pose": "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "tf": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
}


def ros_type_name(cls: type[IdlStruct]) -> str:
    """``pkg/msg/Name`` of a struct named ``pkg::msg::dds_::Name_``."""
    package, _, _, name = cls.__idl_typename__.split("::")
    return f"{package}/msg/{name[:-1]}"


# --- dictionaries -> structs ---------------------------------------------------------------

def _fields(value: dict, names: tuple[str, ...], what: str) -> None:
    # A typo in a block's dictionary must not become a silently zeroed field.
    if not isinstance(value, dict):
        raise TypeError(f"{what}: expected a dictionary, got {type(value).__name__}")
    missing = [n for n in names if n not in value]
    unknown = [k for k in value if k not in names]
    if missing or unknown:
        raise ValueError(f"{what}: " + "; ".join(
            ([f"missing {', '.join(missing)}"] if missing else [])
            + ([f"unknown {', '.join(map(str, unknown))} (fields: {', '.join(names)})"] if unknown else [])))


def _header(h: dict) -> Header:
    if "seq" in h:  # a ROS 1 header's (a message passed on from a ROS 1 bus): ROS 2 has none
        h = {k: v for k, v in h.items() if k != "seq"}
    _fields(h, ("stamp_ns", "frame_id"), "header")
    sec, nanosec = divmod(int(h["stamp_ns"]), NS_PER_S)
    if not -2**31 <= sec < 2**31:
        raise ValueError(f"header stamp {h['stamp_ns']} ns is outside builtin_interfaces/Time's int32 seconds")
    return Header(Time(sec, nanosec), str(h["frame_id"]))


def _bytes(data: Any) -> bytes:
    if isinstance(data, bytes):
        return data
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).tobytes()
    return bytes(data)


def _floats(values: Any) -> list[float]:
    # float32 first, so the float64 handed to the packer is exactly the float32 sent.
    return np.asarray(values, dtype=np.float32).ravel().tolist()


def _xyz(cls: type, v: dict, what: str) -> Any:
    _fields(v, ("x", "y", "z"), what)
    return cls(float(v["x"]), float(v["y"]), float(v["z"]))


def _quaternion(v: dict, what: str) -> Quaternion:
    _fields(v, ("x", "y", "z", "w"), what)
    return Quaternion(float(v["x"]), float(v["y"]), float(v["z"]), float(v["w"]))


_AUDIO_FIELDS = ("format", "channel_count", "sampling_frequency", "frame_sample_count", "data")


def _audio(m: dict) -> AudioFrame:
    _fields(m, ("header", *_AUDIO_FIELDS), "audio")
    return AudioFrame(_header(m["header"]), str(m["format"]), int(m["channel_count"]),
                      int(m["sampling_frequency"]), int(m["frame_sample_count"]), _bytes(m["data"]))


def _source_audio(m: dict) -> SourceAudioFrame:
    _fields(m, ("header", "source_id", *_AUDIO_FIELDS), "source_audio")
    return SourceAudioFrame(_header(m["header"]), int(m["source_id"]), str(m["format"]), int(m["channel_count"]),
                            int(m["sampling_frequency"]), int(m["frame_sample_count"]), _bytes(m["data"]))


_SOURCE_INFO_FIELDS = ("source_id", "source_pos", "longitude", "latitude", "source_energy", "separation_data")


def _source_info(s: dict) -> SourceInfo:
    _fields(s, _SOURCE_INFO_FIELDS, "manyears_tracked source")
    return SourceInfo(int(s["source_id"]), _xyz(Point, s["source_pos"], "source_pos"), float(s["longitude"]),
                      float(s["latitude"]), float(s["source_energy"]), _floats(s["separation_data"]))


def _manyears_tracked(m: dict) -> ManyEarsTrackedAudioSource:
    _fields(m, ("header", "sequence", "tracked_sources"), "manyears_tracked")
    return ManyEarsTrackedAudioSource(_header(m["header"]), int(m["sequence"]),
                                      [_source_info(s) for s in m["tracked_sources"]])


def _odas_sst(m: dict) -> OdasSstArrayStamped:
    _fields(m, ("header", "sources"), "odas_sst")
    sources = []
    for s in m["sources"]:
        _fields(s, ("id", "x", "y", "z", "activity"), "odas_sst source")
        sources.append(OdasSst(int(s["id"]), float(s["x"]), float(s["y"]), float(s["z"]), float(s["activity"])))
    return OdasSstArrayStamped(_header(m["header"]), sources)


def _pose(m: dict) -> PoseStamped:
    _fields(m, ("header", "pose"), "pose")
    _fields(m["pose"], ("position", "orientation"), "pose.pose")
    return PoseStamped(_header(m["header"]), Pose(_xyz(Point, m["pose"]["position"], "pose.position"),
                                                  _quaternion(m["pose"]["orientation"], "pose.orientation")))


def _tf(m: dict) -> TFMessage:
    _fields(m, ("transforms",), "tf")
    transforms = []
    for tr in m["transforms"]:
        _fields(tr, ("header", "child_frame_id", "transform"), "tf transform")
        _fields(tr["transform"], ("translation", "rotation"), "tf transform.transform")
        transforms.append(TransformStamped(
            _header(tr["header"]), str(tr["child_frame_id"]),
            Transform(_xyz(Vector3, tr["transform"]["translation"], "translation"),
                      _quaternion(tr["transform"]["rotation"], "rotation"))))
    return TFMessage(transforms)


_TO_IDL = {"audio": _audio, "source_audio": _source_audio, "manyears_tracked": _manyears_tracked,
           "odas_sst": _odas_sst, "pose": _pose, "tf": _tf}


def to_idl(kind: str, message: dict) -> IdlStruct:
    """The struct of a bus dictionary of ``kind`` (``bus.py`` lists the fields).

    Raises
    ------
    ValueError
        A field is missing or unknown, or a stamp does not fit ``builtin_interfaces/Time``.
    """
    return _TO_IDL[kind](message)


# --- structs -> dictionaries ---------------------------------------------------------------

def _header_dict(h: Header) -> dict:
    return {"stamp_ns": h.stamp.sec * NS_PER_S + h.stamp.nanosec, "frame_id": h.frame_id}


def _xyz_dict(v: Any) -> dict:
    return {"x": v.x, "y": v.y, "z": v.z}


def _quaternion_dict(q: Quaternion) -> dict:
    return {"x": q.x, "y": q.y, "z": q.z, "w": q.w}


def from_idl(kind: str, msg: IdlStruct) -> dict:
    """The bus dictionary of a received struct of ``kind``: ``data`` as ``bytes``,
    ``separation_data`` as a float32 array."""
    if kind in ("audio", "source_audio"):
        out = {"header": _header_dict(msg.header)}
        if kind == "source_audio":
            out["source_id"] = msg.source_id
        out.update(format=msg.format, channel_count=msg.channel_count, sampling_frequency=msg.sampling_frequency,
                   frame_sample_count=msg.frame_sample_count, data=bytes(msg.data))
        return out
    if kind == "manyears_tracked":
        return {"header": _header_dict(msg.header), "sequence": msg.sequence, "tracked_sources": [
            {"source_id": s.source_id, "source_pos": _xyz_dict(s.source_pos), "longitude": s.longitude,
             "latitude": s.latitude, "source_energy": s.source_energy,
             "separation_data": np.asarray(s.separation_data, dtype=np.float32)} for s in msg.tracked_sources]}
    if kind == "odas_sst":
        return {"header": _header_dict(msg.header), "sources": [
            {"id": s.id, "x": s.x, "y": s.y, "z": s.z, "activity": s.activity} for s in msg.sources]}
    if kind == "pose":
        return {"header": _header_dict(msg.header), "pose": {
            "position": _xyz_dict(msg.pose.position), "orientation": _quaternion_dict(msg.pose.orientation)}}
    if kind == "tf":
        return {"transforms": [
            {"header": _header_dict(tr.header), "child_frame_id": tr.child_frame_id, "transform": {
                "translation": _xyz_dict(tr.transform.translation),
                "rotation": _quaternion_dict(tr.transform.rotation)}} for tr in msg.transforms]}
    raise KeyError(kind)
