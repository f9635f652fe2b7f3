"""Sound cards through PortAudio (sounddevice): a live multichannel source and a playback sink.

The source's PortAudio callback thread only converts and copies samples into a
preallocated ring buffer; the graph reads whole hops from it in the main thread.
Every problem on the way -- PortAudio input overflows, a full ring buffer,
underflows, a device that stops -- is counted, timestamped and reported by
:meth:`DeviceSource.status`; none raises in the callback or passes silently.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from flowears.arrays import MicArray
from flowears.block import Block, BlockError, RunContext, Source, StreamMeta
from flowears.blocks.io.nonfinite import FiniteGuard
from flowears.blocks.io.stream import InputStream
from flowears.devices import (
    FORMATS,
    DeviceError,
    DeviceProfile,
    DirectionProfile,
    FoundDevice,
    RingBuffer,
    WavWriter,
    check_settings,
    close_stream,
    find_device,
    find_profile,
    import_sounddevice,
)
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Out, Samples

MAX_EVENTS = 1000       # events kept in status(); later ones are only counted
MERGE_SECONDS = 1.0     # repeated events of one kind within this time are merged into one entry


class Event(dict):
    """A timestamped incident of a live stream (a dict, printed as one line).

    Keys: ``kind`` (``overflow``, ``overrun``, ``underflow``, ``end``), ``t``
    (seconds since the stream started), ``frame`` (input frame index when it
    happened), ``count`` (merged occurrences), ``frames`` (samples lost), ``text``.
    """

    def __str__(self) -> str:
        more = f" (x{self['count']} within {self['t_last'] - self['t']:.1f} s)" if self["count"] > 1 else ""
        lost = f", {self['frames']} frames lost" if self["frames"] else ""
        return f"t={self['t']:.3f} s, frame {self['frame']}: {self['text']}{more}{lost}"


class EventLog:
    """Thread-safe counters and a bounded list of :class:`Event` (callback thread writes, main reads)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.events: list[Event] = []
        self.counts = {"overflow": 0, "overrun": 0, "underflow": 0}
        self.lost_frames = 0
        self.dropped_events = 0
        self.t0 = time.monotonic()

    def note(self, kind: str, text: str, frame: int, frames: int = 0, **extra: Any) -> None:
        now = time.monotonic() - self.t0
        with self.lock:
            if kind in self.counts:
                self.counts[kind] += 1
            self.lost_frames += frames
            last = next((e for e in reversed(self.events[-4:]) if e["kind"] == kind), None)
            if last is not None and kind != "end" and now - last["t_last"] < MERGE_SECONDS:
                last["count"] += 1
                last["frames"] += frames
                last["t_last"] = now
                return
            if len(self.events) >= MAX_EVENTS:
                self.dropped_events += 1
                return
            self.events.append(Event(kind=kind, t=round(now, 4), t_last=now, frame=int(frame), count=1,
                                     frames=int(frames), text=text, **extra))

    def snapshot(self) -> tuple[list[Event], dict[str, int], int, int]:
        with self.lock:
            return ([Event(e) for e in self.events], dict(self.counts), self.lost_frames, self.dropped_events)


@dataclass
class Plan:
    """What the device checks settled: which device, how it is opened, what the graph gets."""

    found: FoundDevice
    profile: DeviceProfile | None
    open_channels: int
    channel_map: tuple[int, ...] | None
    mics: int
    rate: float
    format: str
    array: MicArray | None

    def describe(self) -> str:
        prof = f", profile {self.profile.name}" if self.profile else ""
        cmap = f", channels {list(self.channel_map)}" if self.channel_map is not None else ""
        return (f"{self.found.describe()}: {self.open_channels} ch at {self.rate:g} Hz {self.format}"
                f"{cmap}{prof}")


def _profile_for(value: str | None, found: FoundDevice) -> DeviceProfile | None:
    if value == "none":
        return None
    if value:
        try:
            return find_profile(value)
        except DeviceError as exc:
            raise BlockError(str(exc)) from None
    return found.profile


def _resolve_array(value: Any) -> MicArray | None:
    if value is None:
        return None
    try:
        return MicArray.from_param(value)
    except ValueError as exc:
        raise BlockError(f"the profile's array: {exc}") from None


def _plan(block: Any, kind: str) -> Plan:
    """Find the device and check channel count, map, rate and format against it (no audio flows)."""
    try:
        found = find_device(block.device, kind)
    except DeviceError as exc:
        raise BlockError(str(exc)) from None
    prof = _profile_for(block.profile, found)
    side: DirectionProfile = prof.direction(kind) if prof else DirectionProfile()
    where = f"{kind} device {found.describe()}"
    rate = float(getattr(block, "sample_rate", None) or side.rate or 48000.0)
    fmt = getattr(block, "format", None) or (side.format if kind == "input" else None) or "float32"
    cmap = tuple(block.channel_map) if block.channel_map is not None else side.channel_map
    if cmap is not None:
        if not cmap or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in cmap):
            raise BlockError(f"channel_map must list device channels counted from 0, got {list(cmap)}")
        if len(set(cmap)) != len(cmap) and kind == "output":
            raise BlockError(f"channel_map {list(cmap)} sends two inputs to one output channel")
    array = getattr(block, "array", None)
    if array is None and kind == "input" and side.array:
        array = _resolve_array(side.array)
    declared = block.channels
    if cmap is not None:
        mics = len(cmap)
        open_channels = declared or side.channels or max(cmap) + 1  # a known card opens all its channels
        if open_channels <= max(cmap):
            why = f"channels: {declared}" if declared else f"the card's profile {prof.name!r}"
            raise BlockError(f"channel_map {list(cmap)} uses device channel {max(cmap)}, but {why} opens "
                             f"{open_channels} channels (0..{open_channels - 1})")
    elif declared:
        mics = open_channels = declared
    elif side.channels:
        mics = open_channels = side.channels
    elif kind == "input" and array is not None:
        mics = open_channels = array.count  # a card without profile: its first M channels
    else:
        mics = open_channels = None  # decided by the stream (sink) or the device (source)
    if open_channels is None and kind == "input":
        mics = open_channels = found.max_channels
    if open_channels is not None and open_channels > found.max_channels:
        raise BlockError(f"{where} offers {found.max_channels} {kind} channels, but {open_channels} are "
                         f"needed" + (f" (channel_map {list(cmap)})" if cmap is not None else "") +
                         (f"; the array {array.name!r} has {array.count} microphones" if array is not None
                          and kind == "input" else ""))
    if side.rates and rate not in side.rates:
        raise BlockError(f"{where}: its profile {prof.name!r} lists rates {', '.join(f'{r:g}' for r in side.rates)}"
                         f" Hz, not {rate:g} Hz")
    if fmt not in FORMATS:
        raise BlockError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    try:
        check_settings(found, open_channels or 1, rate, fmt, kind)
    except DeviceError as exc:
        raise BlockError(str(exc)) from None
    if kind == "input" and array is not None and array.count != mics:
        how = (f"channel_map {list(cmap)}" if cmap is not None else
               f"channels: {declared}" if declared else f"profile {prof.name!r}" if prof and side.channels
               else "all of its channels")
        raise BlockError(f"the array {array.name!r} has {array.count} microphones but {where} delivers "
                         f"{mics} channels ({how}); the device offers up to {found.max_channels} input "
                         f"channels. Give a channel_map, channels, or the matching array file")
    return Plan(found, prof, open_channels or 0, cmap, mics or 0, rate, fmt, array)


class DeviceSource(Source):
    """Captures a multichannel sound card live, one hop per frame.

    The device is a spec (``device:NAME``, an index, ``profile:NAME``, ``alsa:PCM``,
    ``hw:1,0``, ``jack:system``; see :mod:`flowears.devices`).  Before the run, the
    channel count, channel map, rate and format are checked against the device
    (PortAudio) and the array's microphone count; a mismatch is an error listing
    what the device offers.  The stream starts at the first read, after every
    block has started, so the buffer does not fill while tables are computed.
    """

    live = True

    samples = Out(Samples("M", "H"))
    device = Param(str, default="default", doc="device spec: device:NAME, N, profile:NAME, alsa:PCM, hw:C,D, "
                   "jack:NAME (see docs/devices.md)")
    profile = Param(str, default=None, nullable=True, doc="hardware/devices profile; default: the one that "
                    "recognises the device; 'none' for no profile")
    stream = Uses(InputStream)
    channels = Param(int, default=None, ge=1, le=256, nullable=True, doc="device channels to open; default: "
                     "from channel_map, the array or the profile")
    channel_map = Param(list[int], default=None, nullable=True, length=(1, None), ge=0,
                        doc="device channel (from 0) of each microphone, in the array's order")
    sample_rate = Param(float, default=None, gt=0, nullable=True, unit="Hz", doc="default: the profile's "
                        "rate, else 48000")
    format = Param(str, default=None, nullable=True, choices=tuple(FORMATS), doc="sample format asked of "
                   "PortAudio; default: the profile's, else float32")
    buffer = Param(float, default=2.0, gt=0, unit="s", doc="ring buffer capacity between the sound card "
                   "and the graph")
    latency = Param(float, default=None, gt=0, nullable=True, unit="s", doc="PortAudio suggested latency; "
                    "default: the device's high latency")
    blocksize = Param(int, default=0, ge=0, unit="samples", doc="frames per PortAudio callback (0: any)")
    record = Param(str, default=None, nullable=True, output="file", doc="save the input the graph receives to this WAV")
    stall_timeout = Param(float, default=2.0, gt=0, unit="s", doc="end the run when the device delivers "
                          "nothing for this long")

    # --------------------------------------------------------------- checks
    def _get_plan(self) -> Plan:
        if getattr(self, "_plan_cache", None) is None:
            self._plan_cache = _plan(self, "input")
        return self._plan_cache

    def derive(self, meta: StreamMeta) -> StreamMeta:
        plan = self._get_plan()
        where = f"device {plan.found.describe()}"
        out = StreamMeta().with_(where, sample_rate=plan.rate, hop=self.hop, delay=0, total_frames=None)
        origin = (f"parameter array of {self.type_name}" if self.array is not None else
                  f"profile {plan.profile.name}" if plan.profile else where)
        return out.with_(origin, array=plan.array)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"M": self._get_plan().mics}

    # -------------------------------------------------------------- running
    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        plan = self._get_plan()
        self._plan_used = plan
        capacity = max(int(math.ceil(self.buffer * plan.rate)), 2 * self.hop, 2 * self.blocksize)
        self._ring = RingBuffer(capacity, plan.mics)
        self._scale = np.float32(1.0 / FORMATS[plan.format])
        identity = plan.channel_map == tuple(range(plan.open_channels))
        self._map = None if plan.channel_map is None or identity else np.asarray(plan.channel_map, np.intp)
        self._tmp = np.zeros((0, plan.mics), np.float32)
        self._log = EventLog()
        self._samples_read = 0
        self._guard = FiniteGuard(self.nonfinite, plan.rate)
        self._captured = 0          # frames the device delivered (accepted or dropped)
        self._limit = int(round(self.duration * plan.rate)) if self.duration is not None else None
        self._end_reason: str | None = None
        self._finished = threading.Event()
        self._stream = None
        self._last_callback = None
        self._callbacks = 0
        self._max_block = 0
        self._wav = None
        if self.record:
            try:
                self._wav = WavWriter(ctx.output_path(self.record), plan.rate, plan.mics,
                                      "int16" if plan.format == "int16" else "float32")
            except OSError as exc:
                raise BlockError(f"cannot record to {self.record}: {exc}") from None
        sd = import_sounddevice()
        self._callback_stop = sd.CallbackStop
        self._stream_started = False
        try:
            self._stream = sd.InputStream(
                device=plan.found.index, channels=plan.open_channels, samplerate=plan.rate, dtype=plan.format,
                blocksize=self.blocksize, latency=self.latency if self.latency is not None else "high",
                callback=self._callback, finished_callback=self._on_finished, dither_off=True)
        except Exception as exc:  # PortAudioError: the device went away or is busy since the check
            raise BlockError(f"cannot open {plan.describe()}: {exc}") from None
        self._device_latency = float(self._stream.latency)

    def _callback(self, indata: np.ndarray, frames: int, time_info: Any, status: Any) -> None:
        # Runs in PortAudio's thread: no allocation in the steady state, no exception may escape.
        try:
            self._last_callback = time.monotonic()
            self._callbacks += 1
            self._max_block = max(self._max_block, frames)
            frame = self._captured
            if status.input_overflow:
                self._log.note("overflow", "input overflow reported by PortAudio (the sound card's buffer "
                               "overran; samples lost before they reached flowears)", frame,
                               startup=self._callbacks == 1)
            if status.input_underflow:
                self._log.note("underflow", "input underflow reported by PortAudio", frame)
            n = frames
            if self._limit is not None:
                n = max(0, min(n, self._limit - self._captured))
            if n:
                if self._tmp.shape[0] < n:
                    self._tmp = np.zeros((max(n, 2 * self._tmp.shape[0]), self._tmp.shape[1]), np.float32)
                tmp = self._tmp[:n]
                src = indata[:n] if self._map is None else indata[:n, self._map]
                np.multiply(src, self._scale, out=tmp, casting="unsafe")
                dropped = self._ring.write(tmp)
                self._captured += n
                if dropped:
                    self._log.note("overrun", f"input buffer full ({self.buffer:g} s): processing is slower "
                                   "than real time, new samples dropped", frame, frames=dropped)
            if self._limit is not None and self._captured >= self._limit:
                self._end(f"duration {self.duration:g} s reached")
                stop = True
            else:
                stop = False
        except Exception as exc:  # never let the audio thread die silently
            self._end(f"capture failed in the audio callback: {type(exc).__name__}: {exc}")
            stop = True
        if stop:
            raise self._callback_stop

    def _gone(self) -> str:
        return (f"the device {self._plan_used.found.describe()} stopped after "
                f"{self._captured / self._plan_used.rate:.2f} s of audio (unplugged, or its sound server quit)")

    def _on_finished(self) -> None:
        if self._end_reason is None:
            self._end(self._gone())
        self._finished.set()
        with self._ring.cond:
            self._ring.cond.notify_all()

    def _end(self, reason: str) -> None:
        if self._end_reason is None:
            self._end_reason = reason
            self._log.note("end", reason, self._captured)
        with self._ring.cond:
            self._ring.cond.notify_all()

    def _ensure_started(self) -> None:
        if self._stream is not None and not self._stream_started:
            self._stream_started = True
            self._log.t0 = time.monotonic()
            self._last_callback = time.monotonic()
            try:
                self._stream.start()
            except Exception as exc:
                raise BlockError(f"cannot start {self._plan_used.describe()}: {exc}") from None

    def read(self, max_frames: int) -> dict[str, np.ndarray] | None:
        self._ensure_started()
        hop, ring = self.hop, self._ring

        def ready() -> bool:
            return ring.available >= hop or self._end_reason is not None or self._finished.is_set()

        while not ring.wait(ready, 0.1):
            silent = time.monotonic() - (self._last_callback or time.monotonic())
            if silent > self.stall_timeout:
                self._end(f"the device {self._plan_used.found.describe()} delivered no audio for "
                          f"{silent:.1f} s (disconnected?)")
            elif self._stream is not None and not self._stream.active and self._callbacks:
                self._end(self._gone())
        avail = ring.available
        if avail < hop:
            if avail == 0:
                return None
            t = 1  # the last partial hop, padded with zeros as a file source does
        else:
            t = min(avail // hop, max(max_frames, 1))
        real = min(avail, t * hop)
        out = np.zeros((t * hop, ring._buf.shape[1]), np.float32)
        ring.read(real, out)
        try:  # a float driver may deliver NaN or inf; checked here, in the main thread, not in the callback
            self._guard.check(out[:real], self._samples_read, f"device {self._plan_used.found.describe()}",
                              f"--set {self.ctx.block_id if self.ctx else 'src'}.nonfinite=zero",
                              "the driver or sound server delivered broken samples (format: int16 cannot "
                              "carry NaN)")
        except BlockError:
            if self._wav is not None:
                self._wav.write(out[:real])  # the recording keeps what the device delivered
            raise
        if self._wav is not None:
            self._wav.write(out[:real])
        self._samples_read += real
        return {"samples": np.ascontiguousarray(out.reshape(t, hop, -1).transpose(0, 2, 1))}

    @property
    def repaired_samples(self) -> int:
        """Non-finite captured samples set to 0 so far (``nonfinite: zero``)."""
        guard = getattr(self, "_guard", None)
        return guard.repaired if guard is not None else 0

    def status(self) -> dict[str, Any]:
        """Counters of the live stream, for the live report and the end of the run.

        Returns
        -------
        dict
            ``overflows`` (PortAudio input overflows plus ring-buffer overruns),
            ``device_overflows``, ``buffer_overruns``, ``underflows``,
            ``dropped_frames`` (samples lost in the ring buffer), ``latency`` (the device's
            input latency, s: PortAudio's figure, or one callback's block when that is larger --
            PortAudio's JACK host API reports 0), ``portaudio_latency``, ``buffer_fill`` (audio
            waiting in the ring buffer, s),
            ``buffer_fill_frames``, ``buffer_capacity`` (s), ``frames_captured``,
            ``frames_read``, ``events`` (list of :class:`Event`), ``events_not_kept``,
            ``end_reason`` (None while running), ``device``.
        """
        plan = getattr(self, "_plan_used", None)
        if plan is None or not hasattr(self, "_log"):
            return {"overflows": 0, "underflows": 0, "latency": 0.0, "buffer_fill": 0.0, "events": [],
                    "end_reason": None}
        events, counts, lost, not_kept = self._log.snapshot()
        fill = self._ring.available
        return {
            "device": plan.describe(),
            "overflows": counts["overflow"] + counts["overrun"],
            "device_overflows": counts["overflow"],
            "buffer_overruns": counts["overrun"],
            "underflows": counts["underflow"],
            "dropped_frames": lost,
            "latency": max(self._device_latency, self._max_block / plan.rate),
            "portaudio_latency": self._device_latency,
            "buffer_fill": fill / plan.rate,
            "buffer_fill_frames": fill,
            "buffer_capacity": self._ring.capacity / plan.rate,
            "frames_captured": self._captured,
            "frames_read": self._samples_read,
            "events": events,
            "events_not_kept": not_kept,
            "end_reason": self._end_reason,
        }

    def stop(self) -> None:
        if getattr(self, "_end_reason", "x") is None:
            self._end("the run stopped")  # before closing: closing calls the finished callback
        stream, self._stream = getattr(self, "_stream", None), None
        if stream is not None:
            problem = close_stream(stream, abort=True)
            if problem:
                self._log.note("end", problem, self._captured)
        wav, self._wav = getattr(self, "_wav", None), None
        if wav is not None:
            wav.close()

    def reset(self) -> None:
        self.stop()
        if self.ctx is not None:
            self.start(self.ctx)


class DeviceSink(Block):
    """Plays a sample stream on a sound card.

    The graph's thread writes into a ring buffer that PortAudio's callback plays
    from; when the buffer is full, :meth:`process` waits, so a graph reading a
    file plays it at the device's pace.  When the buffer runs dry the callback
    plays silence and counts an underflow.  At the end the buffer is played out.
    """

    samples = In(Samples("C", "H"))
    device = Param(str, default="default", doc="device spec (see docs/devices.md)")
    profile = Param(str, default=None, nullable=True, doc="hardware/devices profile; 'none' for none")
    channels = Param(int, default=None, ge=1, le=256, nullable=True, doc="device channels to open; default: "
                     "from channel_map or the input's channel count")
    channel_map = Param(list[int], default=None, nullable=True, length=(1, None), ge=0,
                        doc="device output channel (from 0) of each input channel")
    buffer = Param(float, default=1.0, gt=0, unit="s", doc="ring buffer capacity between graph and device")
    latency = Param(float, default=None, gt=0, nullable=True, unit="s", doc="PortAudio suggested latency")
    blocksize = Param(int, default=0, ge=0, unit="samples", doc="frames per PortAudio callback (0: any)")
    prefill = Param(float, default=0.1, ge=0, unit="s", doc="audio buffered before playback starts")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        self.sample_rate = meta.sample_rate  # read by the checks
        self._plan_cache = _plan(self, "output")
        return meta

    def start(self, ctx: RunContext) -> None:
        self.ctx = ctx
        self.sample_rate = ctx.meta.sample_rate
        plan = getattr(self, "_plan_cache", None) or _plan(self, "output")
        c = int(ctx.sizes.get("C") or 0)
        cmap = plan.channel_map
        if cmap is not None and len(cmap) != c:
            raise BlockError(f"channel_map {list(cmap)} has {len(cmap)} entries but the input has {c} channels")
        n_out = plan.open_channels or c
        if cmap is None and c < n_out:
            plan.channel_map = tuple(range(c))  # the input on the first outputs, silence on the others
        elif cmap is None and c > n_out:
            raise BlockError(f"the input has {c} channels but {n_out} output channels are opened; give a "
                             f"channel_map or channels")
        if n_out > plan.found.max_channels:
            raise BlockError(f"output device {plan.found.describe()} offers {plan.found.max_channels} output "
                             f"channels; the input has {c} (give a channel_map to pick device channels)")
        try:
            check_settings(plan.found, n_out, plan.rate, plan.format, "output")
        except DeviceError as exc:
            raise BlockError(str(exc)) from None
        self._plan_used, self._n_out, self._c = plan, n_out, c
        cmap = plan.channel_map
        self._out_map = None if cmap is None or cmap == tuple(range(n_out)) else np.asarray(cmap, np.intp)
        self._ring = RingBuffer(max(int(math.ceil(self.buffer * plan.rate)), 2 * self.blocksize, 1024), c)
        self._log = EventLog()
        self._played = 0
        self._fed = False
        self._closing = False
        self._written = 0
        self._dropped = 0
        self._tmp = np.zeros((0, c), np.float32)
        self._prefill = min(int(self.prefill * plan.rate), self._ring.capacity)
        sd = import_sounddevice()
        self._stream = sd.OutputStream(
            device=plan.found.index, channels=n_out, samplerate=plan.rate, dtype="float32",
            blocksize=self.blocksize, latency=self.latency if self.latency is not None else "high",
            callback=self._callback, dither_off=True)
        self._device_latency = float(self._stream.latency)

    def _callback(self, outdata: np.ndarray, frames: int, time_info: Any, status: Any) -> None:
        try:
            if status.output_underflow:
                self._log.note("underflow", "output underflow reported by PortAudio", self._played)
            if self._tmp.shape[0] < frames:
                self._tmp = np.zeros((frames, self._c), np.float32)
            got = self._ring.read(frames, self._tmp)
            n = got.shape[0]
            outdata.fill(0)
            if self._out_map is None:
                outdata[:n] = got
            else:
                outdata[:n, self._out_map] = got
            if n < frames and self._fed and not self._closing:
                self._log.note("underflow", "playback buffer ran dry: silence played", self._played,
                               frames=frames - n)
            self._played += n
        except Exception as exc:  # silence rather than a dead audio thread
            outdata.fill(0)
            self._log.note("end", f"playback callback failed: {type(exc).__name__}: {exc}", self._played)

    def process(self, samples: np.ndarray) -> dict:
        t, c, h = samples.shape
        x = np.ascontiguousarray(samples.transpose(0, 2, 1)).reshape(t * h, c)
        pos, total = 0, len(x)
        while pos < total:
            free = self._ring.free
            if free == 0:
                self._start_stream()
                room = lambda: self._ring.free > 0  # noqa: E731
                if not self._ring.wait(room, 1.0 + self._ring.capacity / self._plan_used.rate):
                    self._log.note("end", "the output device stopped taking samples; the rest is dropped",
                                   self._played)
                    self._dropped += total - pos
                    break
                continue
            n = min(free, total - pos)
            self._ring.write(x[pos:pos + n])
            pos += n
            self._written += n
            self._fed = True
        if self._ring.available >= self._prefill:
            self._start_stream()
        return {}

    def _start_stream(self) -> None:
        if self._stream is None or self._stream.active:
            return
        try:
            self._stream.start()
        except Exception as exc:
            raise BlockError(f"cannot start {self._plan_used.describe()}: {exc}") from None

    def status(self) -> dict[str, Any]:
        """``underflows``, ``played_frames``, ``written_frames``, ``dropped_frames``, ``latency``,
        ``buffer_fill`` (s) and ``events``."""
        if not hasattr(self, "_log"):
            return {"underflows": 0, "events": []}
        events, counts, lost, not_kept = self._log.snapshot()
        return {"device": self._plan_used.describe(), "underflows": counts["underflow"],
                "played_frames": self._played, "written_frames": self._written,
                "dropped_frames": self._dropped, "silence_frames": lost, "latency": self._device_latency,
                "buffer_fill": self._ring.available / self._plan_used.rate, "events": events,
                "events_not_kept": not_kept}

    def stop(self) -> None:
        stream, self._stream = getattr(self, "_stream", None), None
        if stream is None:
            return
        try:
            if self._ring.available and not stream.active:
                stream.start()  # a short input that never reached the prefill
            # Play out what is buffered, then the device's own latency.
            self._ring.wait(lambda: self._ring.available == 0,
                            self._ring.available / self._plan_used.rate + 2.0)
            self._closing = True
            time.sleep(min(self._device_latency, 0.5))
        except Exception as exc:  # the device may be gone: still close what can be closed
            self._log.note("end", f"playing out the buffer failed: {exc}", self._played)
        problem = close_stream(stream, abort=False)
        if problem:
            self._log.note("end", problem, self._played)
        st = self.status()
        report = getattr(self.ctx, "report", None)
        if report is not None and (st["underflows"] or st["dropped_frames"] or problem):
            name = self.ctx.block_id
            report.notice(f"{name}: played {st['played_frames']} frames on {st['device']}: {st['underflows']} "
                          f"underflows ({st['silence_frames']} frames of silence), {st['dropped_frames']} "
                          f"frames not played")
            for event in st["events"][:20]:
                report.notice(f"  {name}: {event}")
