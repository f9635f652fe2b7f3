"""Each tracked source's audio out on ROS, one message per source and hop, with its track id."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from flowears.block import Block, RunContext
from flowears.blocks.ros.codec import FORMATS, encode
from flowears.blocks.ros.node import RosNode, open_node
from flowears.blocks.ros.stamps import STAMP_CLOCKS, FrameStamps, Stamps
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, SourceAudio, Tracks


class SourceAudioSink(Block):
    """Publishes separated (or post-filtered) audio per source: ``flowears_msgs/SourceAudioFrame``.

    Each frame, every slot that holds a track gives one message of one hop: its ``source_id`` (the
    track id, as in ``tracks.jsonl`` and the ``source_<id>.wav`` files), then audio_utils' fields for one
    channel.  The stamp is the time of the hop's first sample on the audio's timeline (the processing
    delay taken off), so a subscriber lines each source up with the input and with the others.
    """

    cost = 0.3

    audio = In(SourceAudio("S", "H"))
    tracks = In(Tracks("S"))
    stamps = In(Stamps(), optional=True, doc="the ros source's stamps: headers on the audio's time")
    ros = Uses(RosNode)
    topic = Param(str, default="sources/audio", doc="flowears_msgs/SourceAudioFrame topic")
    frame_id = Param(str, default="mic_array", doc="header frame_id: the array's frame")
    format = Param(str, default="float", choices=tuple(FORMATS), doc="sample format of the messages")
    stamps_clock = Param(str, default="wall", choices=STAMP_CLOCKS,
                         doc="stamps without a stamps input: wall clock (live) or 0 at the start (files)")

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        meta = ctx.inputs["audio"]
        self._rate, self._hop = float(meta.sample_rate), int(meta.hop)
        self._stamps = FrameStamps(self.stamps_clock, self._rate, self._hop, -float(meta.delay))
        self._bus = open_node(self)
        self._publish = self._bus.publisher(self.topic, "source_audio", depth=1000)
        self._published = 0

    def process(self, audio: np.ndarray, tracks: np.ndarray, stamps: np.ndarray | None = None) -> dict:
        t = audio.shape[0]
        for i, stamp in enumerate(self._stamps.take(t, stamps, time.time_ns())):
            header = {"stamp_ns": stamp, "frame_id": self.frame_id}
            for slot, sid in enumerate(tracks[i, :, 0].tolist()):
                if sid < 0:
                    continue
                self._publish({"header": header, "source_id": int(sid), "format": self.format,
                               "channel_count": 1, "sampling_frequency": int(round(self._rate)),
                               "frame_sample_count": self._hop, "data": encode(audio[i, slot][:, None], self.format)})
                self._published += 1
        return {}

    def status(self) -> dict[str, Any]:
        """Messages published (it also keeps the run in one process, beside its bus)."""
        return {"published": getattr(self, "_published", 0), "latency": 0.0, "buffer_fill": 0.0, "events": []}

    def stop(self) -> None:
        bus, self._bus = getattr(self, "_bus", None), None
        if bus is not None:
            bus.close()
