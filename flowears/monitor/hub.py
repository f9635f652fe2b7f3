"""The run's side of the monitor: what the scheduler hands over between batches, kept for the page.

:class:`RunHub` is the scheduler's :class:`~flowears.scheduler.RunObserver`.  On the run's thread it keeps
the last minutes of tracks and potentials (small copies, a few hundred bytes a frame), the audio of the
sources someone listens to, and the run's state; and it applies the parameter changes the page asked
for at the next frame boundary.  The server's thread reads all of it under one lock.  With nobody
connected a batch costs two small array copies and a deque append.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flowears.block import ParamProblems
from flowears.monitor.streams import Streams, find_streams
from flowears.monitor.tuning import TuningLog, describe_tunables
from flowears.scheduler import Retune

HISTORY_SECONDS = 60.0   # tracks and potentials a page that connects late still sees
STATE_EVERY = 0.1        # seconds between updates of the run's state (the page's status line)
AUDIO_KEEP = 4.0         # seconds of a listened source kept for a page that reads too slowly


@dataclass
class Listener:
    """A page listening to one source: the samples not yet sent."""

    stream: str            # the audio stream's label (the sink it feeds, e.g. "postfiltered")
    source: int            # track id
    chunks: list[np.ndarray] = field(default_factory=list)
    samples: int = 0


class RunHub:
    """What the monitor knows of a running graph; the scheduler's observer.

    Parameters
    ----------
    checked : flowears.check.CheckedGraph
    graph : str
        The graph file, as the run names it.
    on_tuned : callable, optional
        Told of every applied change (a dict: frame, t, block, param, value, previous), e.g. to log it in
        ``run.json``; called on the run's thread.
    """

    def __init__(self, checked: Any, graph: str = "", on_tuned: Any = None, input_name: str = "") -> None:
        self.checked, self.graph, self.input_name = checked, graph, input_name
        self.streams: Streams = find_streams(checked)
        self.on_tuned = on_tuned
        self.lock = threading.Lock()
        self.clients = 0
        self.scheduler: Any = None
        self.batches: deque[tuple[int, np.ndarray | None, np.ndarray | None]] = deque()
        self.frames_done = 0
        self.state: dict[str, Any] = {"elapsed": 0.0, "frames": 0, "status": "starting"}
        self.log = TuningLog()
        self.ended = False
        self._pending: list[Retune] = []
        self._listeners: dict[int, Listener] = {}
        self._next_state = 0.0
        self._cpu0 = (time.process_time(), time.perf_counter())
        self.cpu_seconds = 0.0   # CPU time the run's thread spent here (batch_done), for run.json
        rate = self.streams.frame_rate or 1.0
        self._keep_frames = int(HISTORY_SECONDS * rate)

    # ------------------------------------------------------------------ the page's questions
    def info(self) -> dict[str, Any]:
        """What the page needs once: the graph, the array, the streams, the tunable parameters."""
        s = self.streams
        return {"mode": "live", "graph": self.graph, "input": self.input_name, "sample_rate": s.sample_rate,
                "hop": s.hop, "frame_rate": s.frame_rate, "array": s.array, "audio": list(s.audio),
                "tracks": s.tracks is not None, "potentials": s.potentials is not None,
                "tunables": describe_tunables(self.checked), "history_seconds": HISTORY_SECONDS}

    def frames_since(self, frame: int) -> tuple[int, list[tuple[int, np.ndarray | None, np.ndarray | None]]]:
        """The batches holding frames from ``frame`` on, and the frame count so far."""
        with self.lock:
            out = []
            for b in reversed(self.batches):   # newest first: a page asks for the last 0.1 s, not the hour
                if b[0] + _length(b) <= frame:
                    break
                out.append(b)
            return self.frames_done, out[::-1]

    def current_values(self) -> dict[str, dict[str, Any]]:
        """Each tunable parameter's value as the block holds it now."""
        out: dict[str, dict[str, Any]] = {}
        for b, block in self.checked.blocks.items():
            names = block.tunable_params()
            if names:
                values = block.param_values()
                out[b] = {n: values[n] for n in names}
        return out

    # ------------------------------------------------------------------ tuning
    def request_tuning(self, block: str, changes: dict[str, Any]) -> dict[str, Any]:
        """Check a change now (the page gets the check's message at once) and queue it for the next batch.

        Raises
        ------
        ParamProblems
            The change does not fit; nothing is queued.
        KeyError
            No such block.
        """
        target = self.checked.blocks.get(block)
        if target is None:
            raise KeyError(block)
        converted = target.check_tuning(changes)
        with self.lock:
            if self.ended:
                raise ParamProblems([(next(iter(changes), "?"), "cannot change: the run has ended")])
            self._pending.append(Retune(block, converted))
        return converted

    def take_tuning(self) -> list[Retune]:
        if not self._pending:   # the common case, without the lock
            return []
        with self.lock:
            pending, self._pending = self._pending, []
        return pending

    def tuned(self, retune: Retune) -> None:
        t = self.streams.frame_time(retune.frame or 0)
        entries = self.log.add(retune, t)
        if self.on_tuned is not None:
            for entry in entries:
                self.on_tuned(entry)

    # ------------------------------------------------------------------ listening
    def listen(self, client: int, stream: str | None, source: int | None) -> None:
        """Start (or with ``source`` None, stop) sending a source's audio to ``client``."""
        with self.lock:
            if source is None or stream is None:
                self._listeners.pop(client, None)
            else:
                if stream not in self.streams.audio:
                    raise KeyError(stream)
                self._listeners[client] = Listener(stream, int(source))

    def listening(self, client: int) -> bool:
        """Whether ``client`` listens to a source (read without the lock: a hint, :meth:`take_audio` decides)."""
        return client in self._listeners

    def take_audio(self, client: int) -> np.ndarray | None:
        """The samples of the listened source gathered since the last call (float32), or None."""
        with self.lock:
            lst = self._listeners.get(client)
            if lst is None or not lst.chunks:
                return None
            out = np.concatenate(lst.chunks)
            lst.chunks, lst.samples = [], 0
            return out

    # ------------------------------------------------------------------ the scheduler's calls
    def run_started(self, scheduler: Any) -> None:
        self.scheduler = scheduler
        self._cpu0 = (time.process_time(), time.perf_counter())
        with self.lock:
            self.state = {**scheduler.run_state(), "status": "running", "cpu": 0.0}

    def batch_done(self, frame: int, n: int, outputs: dict[str, dict[str, np.ndarray]]) -> None:
        t_cpu = time.thread_time()
        s = self.streams
        if s.tracks is None and s.potentials is None and not self.clients:
            return
        tracks = np.array(outputs[s.tracks[0]][s.tracks[1]]) if s.tracks else None
        pots = np.array(outputs[s.potentials[0]][s.potentials[1]]) if s.potentials else None
        now = time.perf_counter()
        state = None
        if self.clients and now >= self._next_state:
            self._next_state = now + STATE_EVERY
            state = self._run_state(now)
        with self.lock:
            self.batches.append((frame, tracks, pots))
            while self.batches and self.batches[0][0] + _length(self.batches[0]) < frame + n - self._keep_frames:
                self.batches.popleft()
            self.frames_done = frame + n
            if self._listeners:
                self._gather_audio(outputs)
            if state is not None:
                self.state = state
        self.cpu_seconds += time.thread_time() - t_cpu

    def run_ended(self, status: str) -> None:
        """The run is over (``status``: complete, interrupted, failed); the page is told."""
        with self.lock:
            self.ended = True
            final = self._run_state(time.perf_counter()) if self.scheduler is not None else dict(self.state)
            self.state = {**final, "status": status}

    # ------------------------------------------------------------------ internals
    def _run_state(self, now: float) -> dict[str, Any]:
        state = self.scheduler.run_state()
        cpu0, wall0 = self._cpu0
        cpu = time.process_time()
        state["cpu"] = (cpu - cpu0) / max(now - wall0, 1e-9)   # cores busy (1.0: one core)
        self._cpu0 = (cpu, now)
        state["status"] = "running"
        state["tuning_count"] = len(self.log.entries)
        # strict JSON as it is made (the server sends it ten times a second): no NaN or infinity
        return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in state.items()}

    def _gather_audio(self, outputs: dict[str, dict[str, np.ndarray]]) -> None:
        """Each listened source's samples in this batch (its slot in each frame, found by its track id)."""
        for lst in self._listeners.values():
            audio_key, tracks_key = self.streams.audio[lst.stream]
            audio = outputs[audio_key[0]][audio_key[1]]              # (T, S, H)
            ids = outputs[tracks_key[0]][tracks_key[1]][:, :, 0]    # (T, S)
            t, _, h = audio.shape
            mine = ids == lst.source
            samples = np.zeros((t, h), np.float32)                   # silence where the source is not tracked
            rows, slots = np.nonzero(mine)
            samples[rows] = audio[rows, slots]
            lst.chunks.append(samples.reshape(-1))
            lst.samples += t * h
            keep = int(AUDIO_KEEP * (self.streams.sample_rate or 1.0))
            while lst.samples > keep and len(lst.chunks) > 1:      # a page that does not read: drop the oldest
                lst.samples -= lst.chunks.pop(0).size


def _length(batch: tuple[int, np.ndarray | None, np.ndarray | None]) -> int:
    arr = batch[1] if batch[1] is not None else batch[2]
    return 0 if arr is None else int(arr.shape[0])
