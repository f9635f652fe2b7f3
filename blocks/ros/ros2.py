"""ROS 2 through Cyclone DDS, no ROS 2 installation: what a ROS 2 node puts on the wire.

A :class:`Ros2Bus` is a node on the DDS domain ``ROS_DOMAIN_ID`` (default 0) with the conventions
of ROS 2's DDS middlewares, so ``ros2 topic echo``, rviz and rosbag2 see its topics:

- a topic ``/a/b`` is the DDS topic ``rt/a/b`` (``a/b`` and ``~/b`` resolve as ROS 2 does, without
  a namespace);
- a message type ``pkg/msg/Name`` is the DDS type ``pkg::msg::dds_::Name_`` (``ros2_types.py``),
  encoded as XCDR1 little endian;
- QoS: reliable, keep last ``depth``, volatile; transient local for a latched publisher (as
  ``/tf_static``), and a subscriber of ``/tf_static`` asks for it too; the type's hash in the user
  data, as ROS 2 Iron and later put it.

Discovery needs no master, so publishing never waits for anyone missing; but a new publisher
waits (``MATCH_KNOWN``, 1 s at most) for the subscribers of its topic the participant already
knows of to match it, so they get its first messages (DDS matches a new writer asynchronously,
and a volatile writer's messages before that are lost to them).  A subscriber gives discovery
up to ``connect_timeout`` to match a publisher of its topic and tells apart what it saw instead:
no other participant on the domain at all (:class:`NoPeer`, a ``BusUnavailable``: the ROS 2
counterpart of "no master", with the domain and what to check), that topic published with another type
(``ValueError``, as ROS 1's check), or peers without that topic yet (a warning; the subscription
stays, as in ROS 1, for a publisher that starts later).  Received messages are taken on the bus's
own thread.

The buses of a process share one participant per domain (as ROS 2 shares one per context): fewer
threads and sockets, and one discovery round for all the blocks of a graph.
"""

from __future__ import annotations

import logging
import os
import re
import threading
import time
from collections.abc import Callable

from cyclonedds.builtin import (
    BuiltinDataReader,
    BuiltinTopicDcpsParticipant,
    BuiltinTopicDcpsPublication,
    BuiltinTopicDcpsSubscription,
)
from cyclonedds.core import DDSException, InstanceState, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from .bus import Bus, BusUnavailable, Kind, Message, Publish
from .ros2_types import KIND_TYPES, TYPE_HASHES, from_idl, ros_type_name, to_idl

log = logging.getLogger(__name__)

#: Highest domain id whose ports (7400 + 250 * id + ...) fit in 16 bits.
MAX_DOMAIN_ID = 232
#: Seconds ``close`` waits for subscribers to acknowledge what was published.
FLUSH_SECONDS = 2.0
#: Seconds a subscriber that sees peers, but no publisher of its topic, waits for one to match.
PEER_GRACE = 2.0
#: Seconds a new publisher waits for the subscribers of its topic already discovered to match it.
MATCH_KNOWN = 1.0
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_ALL = SampleState.Any | ViewState.Any | InstanceState.Any


class NoPeer(BusUnavailable, ValueError):
    """No other DDS participant on the domain: a :class:`BusUnavailable` that is also a ``ValueError``,
    so a block that reports a subscription's ``ValueError`` to the user reports this one too."""


def domain_id() -> int:
    """The DDS domain of ``ROS_DOMAIN_ID`` (0 when unset), checked."""
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise BusUnavailable(f"ROS_DOMAIN_ID={raw!r} is not a number: set it to the robot's domain, "
                             f"0 to {MAX_DOMAIN_ID}") from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise BusUnavailable(f"ROS_DOMAIN_ID={value} is outside 0..{MAX_DOMAIN_ID}, the domains DDS can map to ports")
    return value


def dds_topic_name(topic: str, node_name: str) -> str:
    """The DDS topic of a ROS 2 topic name: ``/audio`` -> ``rt/audio``.

    Raises
    ------
    ValueError
        The name is not a valid ROS 2 topic name.
    """
    name = topic.strip()
    if name == "~" or name.startswith("~/"):
        name = f"/{node_name}{name[1:]}"
    elif not name.startswith("/"):
        name = "/" + name
    tokens = name[1:].split("/")
    if not name[1:] or not all(_TOKEN.match(tok) for tok in tokens):
        raise ValueError(f"{topic!r} is not a ROS 2 topic name: tokens of letters, digits and underscores, "
                         f"not starting with a digit, separated by single slashes")
    return "rt" + name


def _qos(kind: Kind, depth: int, transient_local: bool) -> Qos:
    # What rmw_cyclonedds_cpp sets for the default profile; XCDR1 is the encoding ROS 2 nodes accept;
    # the user data is the type hash of Iron and later (not matched on: informative).
    return Qos(Policy.Reliability.Reliable(duration(seconds=1)),
               Policy.History.KeepLast(depth),
               Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
               Policy.DataRepresentation(use_cdrv0_representation=True),
               Policy.Userdata(data=f"typehash={TYPE_HASHES[kind]};".encode()))


def _delete(entity: object) -> None:
    # cyclonedds deletes an entity when its object is collected; a bus leaving must not wait for that.
    entity.__del__()


class _Shared:
    """The process's participants, one per domain, counted by the buses using them."""

    lock = threading.Lock()
    participants: dict[int, list] = {}   # domain -> [participant, buses using it]

    @classmethod
    def acquire(cls, domain: int, make: Callable[[], DomainParticipant]) -> DomainParticipant:
        with cls.lock:
            entry = cls.participants.get(domain)
            if entry is None:
                entry = cls.participants[domain] = [make(), 0]
            entry[1] += 1
            return entry[0]

    @classmethod
    def release(cls, domain: int) -> None:
        with cls.lock:
            entry = cls.participants[domain]
            entry[1] -= 1
            if entry[1] == 0:
                del cls.participants[domain]
                _delete(entry[0])   # tells the peers at once, rather than at garbage collection


class Ros2Bus(Bus):
    """A ROS 2 participant on Cyclone DDS (see the module's docstring for the conventions).

    Parameters
    ----------
    node_name : str
        The participant's name, as ROS 2 tools would show the node.
    connect_timeout : float
        Seconds to retry joining the domain, and for a subscriber to find a publisher of its topic.
    """

    generation = "ros2"

    def __init__(self, node_name: str, connect_timeout: float) -> None:
        self.node_name = node_name.lstrip("/")
        self.connect_timeout = float(connect_timeout)
        self.domain_id = domain_id()
        self._participant = _Shared.acquire(self.domain_id, self._join)
        self._topics: dict[str, Topic] = {}
        self._writers: list[DataWriter] = []
        self._readers: dict[ReadCondition, tuple[DataReader, str, Kind, Callable[[Message], None]]] = {}
        self._lock = threading.Lock()
        self._waitset = WaitSet(self._participant)
        self._closed = False
        self._thread: threading.Thread | None = None
        #: Messages received that did not decode (a peer's type differs from ours under the same name).
        self.undecodable = 0

    def _join(self) -> DomainParticipant:
        # Creating a participant fails only on a bad configuration or no usable network interface, which
        # can be transient (an interface coming up at boot): retry, then say what was tried.
        deadline = time.monotonic() + self.connect_timeout
        delay = 0.1
        while True:
            try:
                return DomainParticipant(self.domain_id, qos=Qos(Policy.EntityName(self.node_name)))
            except DDSException as exc:
                if time.monotonic() + delay > deadline:
                    uri = os.environ.get("CYCLONEDDS_URI", "")
                    raise BusUnavailable(
                        f"could not join DDS domain {self.domain_id} (ROS_DOMAIN_ID) within "
                        f"{self.connect_timeout:g} s: {exc}. Check the network interface and, if set, the Cyclone "
                        f"DDS configuration CYCLONEDDS_URI={uri!r}") from exc
                time.sleep(delay)
                delay = min(2 * delay, 1.0)

    def _topic(self, topic: str, kind: Kind) -> Topic:
        name = dds_topic_name(topic, self.node_name)
        if name in self._topics:
            if self._topics[name].data_type is not KIND_TYPES[kind]:
                raise ValueError(f"topic {topic} already carries {ros_type_name(self._topics[name].data_type)} "
                                 f"on this node, not {ros_type_name(KIND_TYPES[kind])}")
            return self._topics[name]
        try:
            self._topics[name] = Topic(self._participant, name, KIND_TYPES[kind])
        except DDSException as exc:  # the process's participant has the topic with another type
            raise ValueError(f"topic {topic} is already used with another message type in this process, not "
                             f"{ros_type_name(KIND_TYPES[kind])}: {exc}") from None
        return self._topics[name]

    def publisher(self, topic: str, kind: Kind, *, latched: bool = False, depth: int = 100) -> Publish:
        """A function publishing one message dictionary of ``kind`` on ``topic`` (transient local if ``latched``)."""
        writer = DataWriter(self._participant, self._topic(topic, kind), qos=_qos(kind, depth, latched))
        self._writers.append(writer)
        self._match_known_readers(writer)

        def publish(message: Message) -> None:
            writer.write(to_idl(kind, message))

        publish.connections = lambda: writer.get_publication_matched_status().current_count  # type: ignore[attr-defined]
        return publish

    def _match_known_readers(self, writer: DataWriter) -> None:
        subscriptions = BuiltinDataReader(self._participant, BuiltinTopicDcpsSubscription)
        try:
            own = str(self._participant.guid)
            known = {str(s.key) for s in subscriptions.read(N=1024)
                     if s.topic_name == writer.topic.name and str(s.participant_key) != own}
        finally:
            _delete(subscriptions)
        deadline = time.monotonic() + min(MATCH_KNOWN, self.connect_timeout)
        # An incompatible reader never matches: hence the bound.
        while known and time.monotonic() < deadline:
            for handle in writer.get_matched_subscriptions():
                data = writer.get_matched_subscription_data(handle)
                if data is not None:
                    known.discard(str(data.key))
            time.sleep(0.005)

    def subscribe(self, topic: str, kind: Kind, callback: Callable[[Message], None], *, depth: int = 100) -> None:
        """Call ``callback`` with each message of ``kind`` on ``topic``, from the bus's thread.

        Waits up to ``connect_timeout`` for a publisher of the topic to match (see the module's docstring).

        Raises
        ------
        NoPeer
            No other DDS participant answered on the domain within ``connect_timeout``.
        ValueError
            ``topic`` is published with another message type (or is not a valid name).
        """
        dds_topic = self._topic(topic, kind)
        transient = dds_topic.name == "rt/tf_static"
        reader = DataReader(self._participant, dds_topic, qos=_qos(kind, depth, transient))
        condition = ReadCondition(reader, _ALL)
        with self._lock:
            self._readers[condition] = (reader, topic, kind, callback)
        self._waitset.attach(condition)
        if self._thread is None:
            self._thread = threading.Thread(target=self._take_loop, name=f"ros2-{self.node_name}", daemon=True)
            self._thread.start()
        self._wait_for_publisher(reader, topic, kind)

    def _wait_for_publisher(self, reader: DataReader, topic: str, kind: Kind) -> None:
        start = time.monotonic()
        participants = BuiltinDataReader(self._participant, BuiltinTopicDcpsParticipant)
        publications = BuiltinDataReader(self._participant, BuiltinTopicDcpsPublication)
        try:
            self._wait_for_match(reader, topic, kind, participants, publications, start)
        finally:
            _delete(participants)
            _delete(publications)

    def _wait_for_match(self, reader: DataReader, topic: str, kind: Kind, participants: BuiltinDataReader,
                        publications: BuiltinDataReader, start: float) -> None:
        own = str(self._participant.guid)
        while reader.get_subscription_matched_status().current_count == 0:
            waited = time.monotonic() - start
            # read, not take: each look sees every participant and publication discovered so far
            peers = [p for p in participants.read(N=256) if str(p.key) != own]
            same_topic = [p for p in publications.read(N=1024) if p.topic_name == reader.topic.name]
            ours = KIND_TYPES[kind].__idl_typename__
            others = sorted({p.type_name for p in same_topic if p.type_name != ours})
            if others:
                raise ValueError(f"{self._where(topic, kind)}: {len(same_topic)} publisher(s) of that topic have the "
                                 f"type {', '.join(others)}, not {ours}: both sides must use the same message")
            if not peers and waited > self.connect_timeout:
                raise NoPeer(
                    f"{self._where(topic, kind)}: no other DDS participant answered on DDS domain {self.domain_id} "
                    f"(ROS_DOMAIN_ID) within {self.connect_timeout:g} s. Check that the publishing side runs, that "
                    f"it uses the same ROS_DOMAIN_ID, and that discovery reaches it (multicast between the machines, "
                    f"or its address in CYCLONEDDS_URI's Peers); the ros blocks' connect_timeout sets how long to "
                    f"wait")
            if peers and waited > min(PEER_GRACE, self.connect_timeout):
                incompatible = reader.get_requested_incompatible_qos_status().total_count
                why = (f"{len(same_topic)} publisher(s) of it did not match: incompatible QoS ({incompatible} "
                       f"time(s)); they must be reliable" if same_topic else
                       "none publishes it yet (ros2 topic list on the publishing side); waiting for one")
                log.warning("%s: %d DDS participant(s) on domain %d, but %s", self._where(topic, kind), len(peers),
                            self.domain_id, why)
                return
            time.sleep(0.05)

    def _where(self, topic: str, kind: Kind) -> str:
        dds = dds_topic_name(topic, self.node_name)
        return f"ROS 2 topic {topic} ({ros_type_name(KIND_TYPES[kind])}, DDS topic {dds})"

    def _take_loop(self) -> None:
        while not self._closed:
            try:
                self._waitset.wait(duration(milliseconds=200))
            except DDSException:
                if self._closed:
                    return
                raise
            with self._lock:
                readers = list(self._readers.values())
            for reader, topic, kind, callback in readers:
                self._take(reader, topic, kind, callback)

    def _take(self, reader: DataReader, topic: str, kind: Kind, callback: Callable[[Message], None]) -> None:
        while not self._closed:
            try:
                samples = reader.take(N=64)
            except Exception:  # noqa: BLE001 - a peer's sample that does not decode as our type
                self.undecodable += 1
                log.exception("ROS 2 topic %s: a message did not decode as %s", topic, ros_type_name(KIND_TYPES[kind]))
                continue
            if not samples:
                return
            for sample in samples:
                if getattr(sample, "sample_info", None) is not None and not sample.sample_info.valid_data:
                    continue
                try:
                    callback(from_idl(kind, sample))
                except Exception:  # noqa: BLE001 - one bad callback must not stop the topics' thread
                    log.exception("ROS 2 topic %s: the subscriber's callback failed", topic)

    def close(self) -> None:
        """Wait (at most ``FLUSH_SECONDS``) for subscribers to acknowledge every message, then leave the domain."""
        if self._closed:
            return
        deadline = time.monotonic() + FLUSH_SECONDS
        for writer in self._writers:
            left = max(0.0, deadline - time.monotonic())
            try:
                writer.wait_for_acks(duration(seconds=left))
            except DDSException:
                pass  # a timeout: nobody acknowledging, which is no reason to hang
        self._closed = True
        self._waitset.set_trigger(True)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        with self._lock:
            # children first: a reader's deletion would take its condition with it
            entities = [*self._writers, *self._readers, *(reader for reader, *_ in self._readers.values()),
                        self._waitset, *self._topics.values()]
            self._writers.clear()
            self._readers.clear()
            self._topics.clear()
        for entity in entities:
            _delete(entity)
        _Shared.release(self.domain_id)
