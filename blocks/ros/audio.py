"""Multichannel audio over ROS: a source that subscribes to an audio topic and a sink that publishes one.

Messages are ``audio_utils/AudioFrame`` (ROS 2: ``audio_utils_msgs/msg/AudioFrame``), the type
odas_ros and audio_utils' capture node use, so a graph can be split between the robot (capture) and
a workstation (processing), or take any audio_utils publisher's stream.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from flowears.block import Block, BlockError, RunContext, Source, StreamMeta
from flowears.blocks.io.aligned import Aligner
from flowears.blocks.io.nonfinite import FiniteGuard
from flowears.blocks.io.stream import InputStream
from flowears.blocks.ros.codec import FORMATS, decode, encode
from flowears.blocks.ros.node import RosNode, open_node
from flowears.blocks.ros.receive import ChunkQueue, Reassembler
from flowears.blocks.ros.stamps import STAMP_CLOCKS, StampClock, Stamps
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Out, Samples

WAIT_EMPTY = 0.25        # s: a source waiting for audio hands the scheduler an empty batch this often (Ctrl-C)
WAITING_NOTICE = 5.0     # s between "waiting for audio" notices


class AudioSource(Source):
    """Subscribes to a multichannel audio topic (``audio_utils/AudioFrame``) and gives the graph its samples.

    Every message is checked against what the graph expects (channel count, rate, format) and a
    mismatch stops the run with the topic's name and both sides.  Messages are placed on the timeline
    by their header stamps: a lost message becomes silence of its length where it was, a late one is
    put back in order when it comes within ``reorder``, and each is counted in the run's report
    (``run.json``'s ``live`` section).  The run ends when no audio came for ``stall_timeout``, or on
    Ctrl-C; the ``stamps`` output gives the ROS time of each frame's first sample to the ros sinks.
    """

    live = True

    samples = Out(Samples("M", "H"))
    stamps = Out(Stamps(), doc="ROS time of each frame's first sample, ns (for the ros sinks' header stamps)")
    topic = Param(str, default="audio", doc="audio topic (audio_utils/AudioFrame)")
    ros = Uses(RosNode)
    stream = Uses(InputStream)
    channels = Param(int, default=None, ge=1, le=256, nullable=True,
                     doc="channels expected in each message; default: the array's microphones")
    sample_rate = Param(float, default=48000.0, gt=0, unit="Hz", doc="rate expected in each message")
    buffer = Param(float, default=10.0, gt=0, unit="s",
                   doc="audio held between the bus and the graph (a slower graph overruns it: silence, counted)")
    reorder = Param(float, default=0.1, ge=0, unit="s",
                    doc="how far past a missing message to wait for it before filling its place with silence")
    wait = Param(float, default=None, gt=0, nullable=True, unit="s",
                 doc="fail when no audio came within this long of the start; default: wait until Ctrl-C")
    stall_timeout = Param(float, default=5.0, gt=0, unit="s", doc="end the run when audio stops for this long")

    def check_params(self) -> list[tuple[str, str]]:
        array = self.stream.array
        if self.channels is None and array is None:
            return [("channels", "or array must be given: the graph must know how many channels the topic "
                                 "carries before the first message arrives")]
        if self.channels is not None and array is not None and array.count != self.channels:
            return [("channels", f"is {self.channels} but the array {array.name!r} has {array.count} "
                                 f"microphones")]
        return []

    @property
    def _m(self) -> int:
        return int(self.channels if self.channels is not None else self.stream.array.count)

    def derive(self, meta: StreamMeta) -> StreamMeta:
        where = f"parameters of {self.type_name} (topic {self.topic})"
        out = StreamMeta().with_(where, sample_rate=float(self.sample_rate), hop=self.hop, delay=0,
                                 total_frames=None)
        return out.with_(f"parameter array of {self.type_name}", array=self.stream.array)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"M": self._m}

    # ------------------------------------------------------------------------------- running
    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        m, rate = self._m, float(self.sample_rate)
        self._rate = rate
        self._queue = ChunkQueue(max(int(math.ceil(self.buffer * rate)), 2 * self.hop), m)
        self._asm = Reassembler(rate, m, int(round(self.reorder * rate)))
        self._lock = threading.Lock()      # the bus thread's callback against stop() and status()
        self._error: str | None = None
        self._end_reason: str | None = None
        self._samples_read = 0
        self._last_message: float | None = None
        self._t_start = time.monotonic()
        self._said_waiting = self._t_start
        self._guard = FiniteGuard(self.nonfinite, rate)
        self._limit = int(round(self.duration * rate)) if self.duration is not None else None
        self._bus = open_node(self)
        try:
            self._bus.subscribe(self.topic, "audio", self._receive, depth=1000)
        except ValueError as exc:
            self.stop()    # the scheduler stops only the blocks that started
            raise BlockError(f"cannot subscribe to {self.topic}: {exc}") from None

    def _expectation(self) -> str:
        array = self.stream.array
        why = f"the array {array.name!r}" if array is not None and self.channels is None else "channels"
        return f"{self._m} channels ({why}) at {self._rate:g} Hz (sample_rate)"

    def _receive(self, msg: dict) -> None:
        # the bus's thread: check, place on the timeline, queue; never raise (the bus would only log it)
        try:
            with self._lock:
                if self._error is not None or self._end_reason is not None:
                    return
                fmt, c, rate = msg["format"], int(msg["channel_count"]), float(msg["sampling_frequency"])
                if c != self._m or rate != self._rate or fmt not in FORMATS:
                    fmt_note = "" if fmt in FORMATS else f"; format {fmt!r} is not read (one of {', '.join(FORMATS)})"
                    self._fail(f"topic {self.topic}: a message has {c} channels at {rate:g} Hz ({fmt}), but the "
                               f"graph expects {self._expectation()}{fmt_note}")
                    return
                x = decode(msg["data"], fmt, c)
                self._last_message = time.monotonic()
                items = self._asm.push(int(msg["header"]["stamp_ns"]), x)
                self._queue.put(items)
        except Exception as exc:  # a malformed message: the run stops and says why
            self._fail(f"topic {self.topic}: cannot read a message: {type(exc).__name__}: {exc}")

    def _fail(self, text: str) -> None:
        self._error = self._error or text
        with self._queue.cond:
            self._queue.cond.notify_all()

    def _end(self, reason: str) -> None:
        with self._lock:
            if self._end_reason is None:
                self._end_reason = reason
                self._queue.put(self._asm.flush())  # the gaps left waiting for late messages

    def read(self, max_frames: int) -> dict[str, np.ndarray] | None:
        hop, q = self.hop, self._queue
        deadline = time.monotonic() + WAIT_EMPTY
        with q.cond:
            while q.available < hop and self._error is None and self._end_reason is None:
                now = time.monotonic()
                if now >= deadline:
                    break
                q.cond.wait(min(0.05, deadline - now))
        if self._error is not None:
            raise BlockError(self._error)
        if q.available < hop and self._end_reason is None:
            self._check_silence()
            if q.available < hop and self._end_reason is None:
                return self._empty()   # no audio yet: the scheduler looks at Ctrl-C, then asks again
        avail = q.available
        if self._limit is not None:
            avail = min(avail, self._limit - self._samples_read)
        if avail <= 0:
            return None
        t = min(avail // hop, max(max_frames, 1)) if avail >= hop else 1   # the last hop padded with zeros
        real = min(avail, t * hop)
        out = np.zeros((t * hop, self._m), np.float32)
        out[:real] = q.take(real)
        self._guard.check(out[:real], self._samples_read, f"topic {self.topic}",
                          f"--set {self.ctx.block_id}.nonfinite=zero", "the publisher sent broken samples")
        first = self._samples_read
        self._samples_read += real
        if self._limit is not None and self._samples_read >= self._limit:
            self._end(f"duration {self.duration:g} s reached")
        t0 = self._asm.t0 or 0
        stamps = t0 + np.rint((first + hop * np.arange(t)) * (1e9 / self._rate)).astype(np.int64)
        return {"samples": np.ascontiguousarray(out.reshape(t, hop, -1).transpose(0, 2, 1)), "stamps": stamps}

    def _empty(self) -> dict[str, np.ndarray]:
        return {"samples": np.zeros((0, self._m, self.hop), np.float32), "stamps": np.zeros(0, np.int64)}

    def _check_silence(self) -> None:
        now = time.monotonic()
        if self._last_message is None:
            waited = now - self._t_start
            if self.wait is not None and waited > self.wait:
                raise BlockError(f"no audio on topic {self.topic} within {self.wait:g} s: "
                                 f"{self._publishers_note()}")
            if now - self._said_waiting > WAITING_NOTICE and self.ctx.report is not None:
                self._said_waiting = now
                self.ctx.report.notice(f"{self.ctx.block_id}: waiting for audio on topic {self.topic} "
                                       f"({waited:.0f} s so far; {self._publishers_note()})")
        elif now - self._last_message > self.stall_timeout:
            self._end(f"no audio on topic {self.topic} for {self.stall_timeout:g} s (stall_timeout): the "
                      f"publisher stopped")

    def _publishers_note(self) -> str:
        return (f"is a publisher running (on the robot: flowears run graphs/manyears-ros-robot.yaml), on the "
                f"same master or DDS domain? (rostopic info {self.topic} / ros2 topic info {self.topic})")

    @property
    def exhausted(self) -> bool:
        return self._end_reason is not None and self._queue.available == 0

    def status(self) -> dict[str, Any]:
        """Counters of the stream for the live report and ``run.json``.

        Returns
        -------
        dict
            ``topic``, ``messages``, ``dropped_messages`` (estimated from the gaps), ``gaps``,
            ``gap_samples`` (silence put where audio was missing), ``reordered_messages`` (put back in
            order), ``late_messages`` (dropped: their place was already filled, or a duplicate),
            ``overflows`` (buffer overruns: the graph was slower than the stream), ``overrun_samples``,
            ``underflows`` (0), ``latency``, ``buffer_fill`` (s), ``frames_read``, ``end_reason``, ``events``.
        """
        if not hasattr(self, "_asm"):
            return {"overflows": 0, "underflows": 0, "latency": 0.0, "buffer_fill": 0.0, "events": [],
                    "end_reason": None}
        with self._lock:
            c, q = self._asm.counts, self._queue
            st = {
                "topic": self.topic, "messages": c.messages, "dropped_messages": c.dropped, "gaps": c.gaps,
                "gap_samples": c.gap_samples, "reordered_messages": c.reordered, "late_messages": c.late,
                "overflows": q.overruns, "overrun_samples": q.overrun_samples, "underflows": 0,
                "latency": 0.0, "buffer_fill": q.available / self._rate, "frames_read": self._samples_read,
                "end_reason": self._end_reason, "events": [],
            }
        problems = [f"{c.dropped} messages missing ({c.gaps} gaps, {c.gap_samples} samples of silence put in "
                    f"their place)"] if c.gaps else []
        if c.late:
            problems.append(f"{c.late} messages came after their place was filled, or twice, and were dropped")
        if c.reordered:
            problems.append(f"{c.reordered} messages came out of order and were put back in place")
        if q.overruns:
            problems.append(f"{q.overruns} buffer overruns: the graph was slower than the stream, "
                            f"{q.overrun_samples} samples replaced by silence")
        st["events"] = [f"topic {self.topic}: {p}" for p in problems]
        return st

    def stop(self) -> None:
        bus, self._bus = getattr(self, "_bus", None), None
        if bus is not None:
            bus.close()
        if getattr(self, "_end_reason", "x") is None:
            self._end("the run stopped")


class AudioSink(Block):
    """Publishes a multichannel sample stream on an audio topic, one ``audio_utils/AudioFrame`` per hop.

    Header stamps follow the audio, not the time each message is sent: the first sample's time
    (``stamps: wall``, the wall clock when the first hop arrived minus its length; ``stream``, 0)
    plus the samples published since, so a receiver places every message exactly.  Publishing
    returns once the message is handed to every subscriber (ROS 1) or to DDS (ROS 2), so a run that
    ends or is interrupted loses nothing it published.
    """

    samples = In(Samples("C", "H"))
    topic = Param(str, default="audio", doc="audio topic (audio_utils/AudioFrame)")
    ros = Uses(RosNode)
    frame_id = Param(str, default="mic_array", doc="header frame_id: the array's frame")
    format = Param(str, default="float", choices=tuple(FORMATS),
                   doc="sample format of the messages (float: the samples exactly; signed_16: half the bytes)")
    stamps = Param(str, default="wall", choices=STAMP_CLOCKS,
                   doc="wall: stamps on the wall clock (live); stream: 0 at the first sample (files)")
    subscribers = Param(int, default=0, ge=0, doc="wait for this many subscribers before publishing (a file "
                        "played into ROS, so its start is not lost)")
    subscriber_timeout = Param(float, default=30.0, gt=0, unit="s", doc="how long to wait for them")

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        meta = ctx.meta
        self._rate, self._c, self._hop = float(meta.sample_rate), int(ctx.sizes["C"]), int(meta.hop)
        self._align = Aligner(meta.delay, ctx.clock)
        self._clock = StampClock(self.stamps, self._rate)
        self._published = 0
        self._bus = open_node(self)
        self._publish = self._bus.publisher(self.topic, "audio", depth=1000)
        self._waited = self.subscribers == 0

    def _wait_subscribers(self) -> None:
        self._waited = True
        count = getattr(self._publish, "connections", None)
        if count is None:
            return
        deadline = time.monotonic() + self.subscriber_timeout
        while count() < self.subscribers:
            if time.monotonic() > deadline:
                raise BlockError(f"topic {self.topic}: {count()} subscribers after {self.subscriber_timeout:g} s, "
                                 f"{self.subscribers} asked for (subscribers)")
            time.sleep(0.02)

    def process(self, samples: np.ndarray) -> dict:
        t, c, h = samples.shape
        if not self._waited:
            self._wait_subscribers()
        start, part = self._align.take(samples.transpose(1, 0, 2).reshape(c, t * h))
        n = part.shape[-1]
        if n:
            self._clock.begin(time.time_ns(), n)
        for at in range(0, n, self._hop):
            chunk = part[:, at:at + self._hop].T
            self._publish({
                "header": {"stamp_ns": self._clock.at(start + at), "frame_id": self.frame_id},
                "format": self.format, "channel_count": c, "sampling_frequency": int(round(self._rate)),
                "frame_sample_count": len(chunk), "data": encode(chunk, self.format),
            })
            self._published += 1
        return {}

    def status(self) -> dict[str, Any]:
        """``topic`` and ``published`` messages (it also keeps the run in one process, beside its bus)."""
        return {"topic": self.topic, "published": getattr(self, "_published", 0), "latency": 0.0,
                "buffer_fill": 0.0, "events": []}

    def stop(self) -> None:
        bus, self._bus = getattr(self, "_bus", None), None
        if bus is not None:
            bus.close()
