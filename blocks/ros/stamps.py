"""Header stamps from the audio's own time, so every message says when its sound was heard.

A ros source gives the graph a ``stamps`` stream: the ROS time of each frame's first sample, in
nanoseconds.  Sinks stamp what they publish from it (shifted to the centre of the analysis frame, as
``tracks.jsonl``'s ``t``); without it, from the wall clock at the first frame (live) or from 0
(files), advanced by the samples seen, never by when a message happens to be sent.
"""

from __future__ import annotations

import numpy as np

from flowears.ports import PortType

STAMP_CLOCKS = ("wall", "stream")


def Stamps() -> PortType:
    """Per-frame ROS time of the frame's first input sample: ``()`` int64, nanoseconds."""
    return PortType("stamps", (), np.int64, doc="ROS time of each frame's first sample, ns")


class StampClock:
    """Stamps of a sample stream: an origin fixed at the first batch, then the sample count.

    Parameters
    ----------
    mode : {"wall", "stream"}
        ``wall``: the origin is the wall clock when the first batch arrived, less its length;
        ``stream``: the origin is 0.
    rate : float
        Hz.
    """

    def __init__(self, mode: str, rate: float) -> None:
        self.mode, self.rate = mode, float(rate)
        self.origin: int | None = None

    def begin(self, now_ns: int, samples: int) -> None:
        """Fix the origin if not yet: ``now_ns`` is when a batch of ``samples`` samples arrived."""
        if self.origin is None:
            self.origin = 0 if self.mode == "stream" else int(now_ns - round(samples * 1e9 / self.rate))

    def at(self, sample: float) -> int:
        """Stamp, ns, of a (fractional) sample index of the stream."""
        return int((self.origin or 0) + round(sample * 1e9 / self.rate))


class FrameStamps:
    """The stamp of each frame a sink publishes.

    Parameters
    ----------
    mode : {"wall", "stream"}
        Used when no ``stamps`` input is connected (see :class:`StampClock`).
    rate : float
        Hz.
    hop : int
        Samples per frame.
    offset : float
        Samples from a frame's first input sample to the instant its output describes (for tracks,
        the analysis frame's centre less the stream's delay).
    """

    def __init__(self, mode: str, rate: float, hop: int, offset: float) -> None:
        self.clock = StampClock(mode, rate)
        self.hop, self.offset = int(hop), float(offset)
        self.frame = 0
        self._last: tuple[int, int] | None = None   # (stamp, frame) last taken from the stamps stream

    def take(self, t: int, stamps: np.ndarray | None, now_ns: int) -> list[int]:
        """Stamps, ns, of the next ``t`` frames; ``stamps`` the source's ``(t,)`` or None."""
        out = []
        shift = int(round(self.offset * 1e9 / self.clock.rate))
        period = self.hop * 1e9 / self.clock.rate
        if stamps is None:
            self.clock.begin(now_ns, t * self.hop)
        for i in range(t):
            if stamps is None:
                base = self.clock.at((self.frame + i) * self.hop)
            else:
                s = int(stamps[i])
                # the scheduler's drain frames after the input's end carry no stamp: keep counting
                if self._last is not None and s <= self._last[0]:
                    s = int(self._last[0] + round((self.frame + i - self._last[1]) * period))
                else:
                    self._last = (s, self.frame + i)
                base = s
            out.append(base + shift)
        self.frame += t
        return out
