"""Received audio back on its own timeline: messages placed by their header stamps, gaps as silence.

A message's place is its stamp's offset from the first message's, in samples, so a lost message
leaves a gap of silence where it was and everything after stays where it belongs (never shifted
earlier), and messages that arrive out of order within a short window are put back in order.
Neither class knows ROS: they take stamps and sample arrays.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

DRIFT_GAIN = 1 / 64   # share of an on-time message's stamp offset the timeline's origin takes up


@dataclass
class Counts:
    """What happened to the messages of a stream (all counts since the start)."""

    messages: int = 0           # received
    reordered: int = 0          # arrived after a later one, put back in place
    late: int = 0               # arrived after their place was filled (with silence), or twice: dropped
    gaps: int = 0               # runs of missing audio filled with silence
    gap_samples: int = 0        # samples of silence those runs hold
    dropped: int = 0            # messages the gaps stand for (gap samples / message length)


class Reassembler:
    """Orders messages by stamp and fills what is missing with silence.

    Parameters
    ----------
    rate : float
        Sampling rate, Hz.
    channels : int
    window : int
        Samples of audio a gap waits for a late message: once a message more than this beyond
        the gap has arrived, the gap is filled with silence.
    tolerance : int or None
        Stamps within this many samples of where a message is expected are taken as on time
        (publishers that stamp with a jittery clock); default half a message.
    """

    def __init__(self, rate: float, channels: int, window: int, tolerance: int | None = None) -> None:
        self.rate, self.channels, self.window = float(rate), int(channels), int(window)
        self.tolerance = tolerance
        self.t0: int | None = None         # stamp of the first message, ns
        self.next = 0                      # timeline position (samples) of the next sample due out
        self.pending: dict[int, np.ndarray] = {}
        self.counts = Counts()
        self._length = 0                   # samples of the last message (for the dropped-message estimate)

    def position(self, stamp_ns: int) -> int:
        """Timeline position, in samples, of a stamp."""
        return int(round((stamp_ns - (self.t0 or 0)) * self.rate / 1e9))

    def push(self, stamp_ns: int, samples: np.ndarray) -> list[np.ndarray | int]:
        """Take one message; return what is now due out, in order.

        Parameters
        ----------
        stamp_ns : int
            The message's header stamp, ns: the time of its first sample.
        samples : numpy.ndarray
            ``(n, channels)`` float32.

        Returns
        -------
        list
            Sample arrays ``(n, channels)``, and ints for runs of that many samples of silence.
        """
        c = self.counts
        c.messages += 1
        n = len(samples)
        self._length = n or self._length
        if self.t0 is None:
            self.t0 = int(stamp_ns)
        tol = self.tolerance if self.tolerance is not None else n // 2
        pos = self.position(stamp_ns)
        if pos < self.next - tol or pos in self.pending:
            c.late += 1
            return []
        if abs(pos - self.next) <= tol:
            # on time: a jittery stamp does not move the audio; the timeline's origin follows the stamps a
            # little (a publisher's clock that drifts against its sample rate would otherwise leave the
            # tolerance after a while, and every message would look late)
            if pos != self.next and not self.pending:
                self.t0 += int(round(DRIFT_GAIN * (pos - self.next) * 1e9 / self.rate))
            pos = self.next
        if self.pending and pos < max(self.pending):
            c.reordered += 1
        self.pending[pos] = samples
        return self._release(force=False)

    def flush(self) -> list[np.ndarray | int]:
        """Everything still waiting, gaps filled (the end of the stream)."""
        return self._release(force=True)

    def _release(self, force: bool) -> list[np.ndarray | int]:
        out: list[np.ndarray | int] = []
        while self.pending:
            first = min(self.pending)
            tol = self.tolerance if self.tolerance is not None else len(self.pending[first]) // 2
            if first - self.next > tol:
                newest = max(p + len(x) for p, x in self.pending.items())
                if not force and newest - self.next <= self.window:
                    break                  # a late message may still fill the gap
                gap = first - self.next
                self.counts.gaps += 1
                self.counts.gap_samples += gap
                self.counts.dropped += max(1, round(gap / max(self._length, 1)))
                out.append(gap)
                self.next = first
            x = self.pending.pop(first)
            if first < self.next - tol:    # overlaps what went out (two messages stamped alike)
                self.counts.late += 1
                continue
            out.append(x)                  # within the tolerance: on time, where the last one ended
            self.next += len(x)
        return out


class ChunkQueue:
    """A bounded queue of audio between the bus's thread and the graph's, silence stored as a count.

    ``capacity`` bounds the samples of audio held; when it is full new audio is dropped and stands
    as silence of the same length (counted as an overrun), so the timeline never shifts.

    Parameters
    ----------
    capacity : int
        Samples of audio it holds.
    channels : int
    """

    def __init__(self, capacity: int, channels: int) -> None:
        self.capacity, self.channels = int(capacity), int(channels)
        self._chunks: deque[np.ndarray | int] = deque()
        self._audio = 0          # samples of audio held
        self.available = 0       # samples held, silence included
        self.overruns = 0
        self.overrun_samples = 0
        self.cond = threading.Condition()

    def put(self, items: list[np.ndarray | int]) -> None:
        with self.cond:
            for item in items:
                if not isinstance(item, int) and self._audio + len(item) > self.capacity:
                    self.overruns += 1
                    self.overrun_samples += len(item)
                    item = len(item)
                if isinstance(item, int):
                    if not item:
                        continue
                    if self._chunks and isinstance(self._chunks[-1], int):
                        self._chunks[-1] += item
                    else:
                        self._chunks.append(item)
                    self.available += item
                else:
                    self._chunks.append(item)
                    self._audio += len(item)
                    self.available += len(item)
            self.cond.notify_all()

    def take(self, n: int) -> np.ndarray:
        """The next ``min(n, available)`` samples, ``(n, channels)`` float32."""
        with self.cond:
            n = min(n, self.available)
            out = np.zeros((n, self.channels), np.float32)
            at = 0
            while at < n:
                head = self._chunks[0]
                size = head if isinstance(head, int) else len(head)
                k = min(size, n - at)
                if isinstance(head, int):
                    if k == size:
                        self._chunks.popleft()
                    else:
                        self._chunks[0] = size - k
                else:
                    out[at:at + k] = head[:k]
                    if k == size:
                        self._chunks.popleft()
                    else:
                        self._chunks[0] = head[k:]
                    self._audio -= k
                at += k
            self.available -= n
            return out
