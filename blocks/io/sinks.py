"""Sinks: WAV files, per-source WAV files and JSON lines."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import IO

import numpy as np
import soundfile as sf

from flowears.block import Block, BlockError, RunContext
from flowears.blocks.io.aligned import Aligner
from flowears.params import Param
from flowears.ports import AnyType, In, Samples, SourceAudio, Tracks

SUBTYPES = ("FLOAT", "PCM_16", "PCM_24", "PCM_32")


SFC_SET_ADD_PEAK_CHUNK = 0x1050   # libsndfile commands (sndfile.h)
SFC_UPDATE_HEADER_NOW = 0x1060
HEADER_EVERY = 1.0     # seconds of audio between header updates: a killed run loses at most this much
SKIP_FRAMES = 1 << 16  # silences this long or longer are holes in the file, not written zeros (GrowingWav.skip)
IDLE_CLOSE = 60.0      # seconds of audio after which a per-source file whose id is gone is closed (reopened
                       # if the id comes back): a long live run has hundreds of ids, a process 1024 files
FSYNC_EVERY = 10.0     # seconds of audio between writes to the disk itself (power loss)


class GrowingWav:
    """A WAV file being written whose header is brought up to date every second of audio.

    libsndfile writes the sizes into the header only when the file is closed; a process killed
    before that (SIGKILL, the OOM killer, a power cut) would leave a header that says 0 frames, and
    readers would see an empty file.  Here the header is rewritten every ``HEADER_EVERY`` seconds of
    audio (a seek and 44 bytes) and the file is synced to disk every ``FSYNC_EVERY`` seconds, so at
    most the last second is lost to a kill.  The samples in between are held in memory and written with
    the header update: what a reader can see of the file is the same.

    Parameters
    ----------
    path : pathlib.Path
    rate : float
        Hz.
    channels : int
    subtype : str
        libsndfile sample format (``"FLOAT"``, ``"PCM_16"``...).
    """

    def __init__(self, path: Path, rate: float, channels: int, subtype: str, append: bool = False) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            if append:   # a file this class wrote and closed: go on at its end
                self.file = sf.SoundFile(str(path), "r+")
                self.file.seek(0, sf.SEEK_END)
            else:
                self.file = sf.SoundFile(str(path), "w", samplerate=int(round(rate)), channels=channels,
                                         subtype=subtype, format="WAV")
        except (sf.LibsndfileError, RuntimeError, OSError) as exc:
            raise BlockError(f"cannot write {path}: {exc}") from None
        if not append:
            _no_peak_chunk(self.file)
        self.path = path
        self.channels = channels
        self.frames = self.file.frames if append else 0     # frames written or held
        self._header_every = max(1, int(rate * HEADER_EVERY))
        self._fsync_every = max(1, int(rate * FSYNC_EVERY))
        self._since_header = self._since_fsync = 0
        self._held: list[np.ndarray] = []

    def write(self, samples: np.ndarray) -> None:
        """Append ``(n,)`` or ``(n, channels)`` samples.

        They are held here and handed to libsndfile once a header update is due (or at :meth:`close`): a
        reader sees the samples up to the header's sizes, so holding them until then loses nothing more to a
        kill, and one write a second costs less than one a hop (about 70 us a call through soundfile).
        """
        self._held.append(np.array(samples))
        self._since_header += len(samples)
        self.frames += len(samples)
        if self._since_header >= self._header_every:
            self.sync()

    def skip(self, n: int) -> None:
        """Append ``n`` frames of silence.

        Long runs are not written: the file position moves past them and one zero frame ends them, which
        leaves a hole in the file on filesystems that have them (ext4, tmpfs, XFS...): the gap reads as zeros
        and takes no disk space.  A per-source file of a long live run is mostly such gaps.
        """
        if n <= 0:
            return
        if n < SKIP_FRAMES:
            self.write(np.zeros((n, self.channels) if self.channels > 1 else n, np.float32))
            return
        self._write_held()
        self.file.seek(self.frames + n - 1)
        self.frames += n - 1
        self.write(np.zeros((1, self.channels) if self.channels > 1 else 1, np.float32))
        self.sync()

    def _write_held(self) -> None:
        if self._held:
            held = self._held[0] if len(self._held) == 1 else np.concatenate(self._held)
            self._held = []
            self.file.write(held)

    def sync(self) -> None:
        """Write the samples held and the header's sizes now (and the data to disk when ``FSYNC_EVERY`` has
        passed)."""
        self._write_held()
        lib, ffi = getattr(sf, "_snd", None), getattr(sf, "_ffi", None)
        if lib is not None and ffi is not None and hasattr(lib, "sf_command"):
            lib.sf_command(self.file._file, SFC_UPDATE_HEADER_NOW, ffi.NULL, 0)
        self._since_fsync += self._since_header
        self._since_header = 0
        if self._since_fsync >= self._fsync_every:
            self.file.flush()   # libsndfile's sf_write_sync: fsync
            self._since_fsync = 0

    def close(self) -> None:
        self._write_held()
        self.file.close()


def _no_peak_chunk(f: sf.SoundFile) -> None:
    """Leave out libsndfile's PEAK chunk of float files.

    It holds a time stamp (so the same audio never gave the same file twice) and the running peak of
    every channel, which libsndfile updates sample by sample: two thirds of the cost of a float write.
    soundfile has no public call for it; without its internals the chunk simply stays.
    """
    lib, ffi = getattr(sf, "_snd", None), getattr(sf, "_ffi", None)
    if lib is not None and ffi is not None and hasattr(lib, "sf_command"):
        lib.sf_command(f._file, SFC_SET_ADD_PEAK_CHUNK, ffi.NULL, 0)


def _prepare(samples: np.ndarray, subtype: str) -> np.ndarray:
    # libsndfile wraps around on integer overflow; clip so loud output saturates instead.
    return np.clip(samples, -1.0, 1.0) if subtype != "FLOAT" else samples


class WavSink(Block):
    """Writes a sample stream to a WAV file aligned with the input (the processing delay removed).

    The header is brought up to date every second of audio and when the run stops (also on a
    signal), so the file is valid at any moment: a killed run loses at most the last second.
    """

    samples = In(Samples("C", "H"))
    path = Param(str, output="file", doc="output WAV file (relative paths go to the run's output folder)")
    subtype = Param(str, default="FLOAT", choices=SUBTYPES, doc="sample format")
    align = Param(bool, default=True, doc="drop the processing delay so the output lines up with the input")

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        self._file = GrowingWav(ctx.output_path(self.path), meta.sample_rate, ctx.sizes["C"], self.subtype)
        self._align = Aligner(meta.delay if self.align else 0, ctx.clock)

    def process(self, samples: np.ndarray) -> dict:
        t, c, h = samples.shape
        _, part = self._align.take(samples.transpose(1, 0, 2).reshape(c, t * h))
        if part.shape[-1]:
            self._file.write(_prepare(part.T, self.subtype))
        return {}

    def stop(self) -> None:
        if getattr(self, "_file", None) is not None:
            self._file.close()
            self._file = None


class SourceWavs(Block):
    """Writes one mono WAV per track id (``dir/source_<id>.wav``), each as long as the input.

    A file starts when its id first appears and is zero where that source is
    not tracked, so every file lines up with the input timeline.  Headers are brought up
    to date every second of audio, so a killed run leaves every file readable.  The zeros of a long
    absence are a hole in the file (no disk space, where the filesystem has them), and the file of an id
    gone for a minute of audio is closed, and reopened if the id comes back: a live run of hours makes
    hundreds of ids without filling the disk or running out of file handles.
    """

    cost = 0.3  # relative CPU per frame, for flowears.stages

    audio = In(SourceAudio("S", "H"))
    tracks = In(Tracks("S"))
    dir = Param(str, output="dir", doc="output folder (relative paths go to the run's output folder)")
    subtype = Param(str, default="FLOAT", choices=SUBTYPES, doc="sample format")

    def start(self, ctx: RunContext) -> None:
        self._dir = ctx.output_path(self.dir)
        self._dir.mkdir(parents=True, exist_ok=True)
        self._rate = ctx.inputs["audio"].sample_rate
        self._align = Aligner(ctx.inputs["audio"].delay, ctx.clock)
        self._files: dict[int, GrowingWav] = {}
        self._written: dict[int, int] = {}     # every id's samples so far, its file open or closed
        self._idle = max(1, int(round(self._rate * IDLE_CLOSE)))
        self._end = 0

    def _path(self, sid: int) -> Path:
        return self._dir / f"source_{sid}.wav"

    def _file(self, sid: int, start: int) -> GrowingWav:
        f = self._files.get(sid)
        if f is None:
            if sid in self._written:           # closed while the id was away: go on where it ended
                f = GrowingWav(self._path(sid), self._rate, 1, self.subtype, append=True)
                self._files[sid] = f
            else:
                f = GrowingWav(self._path(sid), self._rate, 1, self.subtype)
                self._files[sid], self._written[sid] = f, 0
            self._pad(sid, start)
        return f

    def _pad(self, sid: int, upto: int) -> None:
        gap = upto - self._written[sid]
        if gap > 0:
            self._files[sid].skip(gap)
            self._written[sid] += gap

    def _close_idle(self) -> None:
        # over the open files only: every id ever seen would grow the work of each hop over a long run
        for sid in [s for s in self._files if self._end - self._written[s] > self._idle]:
            self._files.pop(sid).close()

    def process(self, audio: np.ndarray, tracks: np.ndarray) -> dict:
        t, s, h = audio.shape
        if t == 0:
            return {}
        # The whole batch through the aligner at once, then one write per source and run of frames (a
        # slot holding the same id), instead of one per frame: the same samples land in the same files.
        pos = self._align.stream_pos - self._align.delay      # input-timeline index of the batch's sample 0
        start, part = self._align.take(audio.transpose(1, 0, 2).reshape(s, t * h))
        length = part.shape[-1]
        if not length:
            return {}
        lo = start - pos                                        # batch samples [lo, lo + length) are kept
        first, last = lo // h, (lo + length - 1) // h           # frames with kept samples
        runs = []
        for slot, col in enumerate(tracks[first:last + 1, :, 0].astype(np.int64).T.tolist()):
            a = 0
            for b in range(1, len(col) + 1):
                if b < len(col) and col[b] == col[a]:
                    continue
                if col[a] >= 0:
                    # frames first+a .. first+b-1 hold id col[a] in this slot; clipped to the kept samples
                    i0 = max((first + a) * h, lo) - lo
                    i1 = min((first + b) * h, lo + length) - lo
                    runs.append((start + i0, slot, col[a], i0, i1))
                a = b
        runs.sort()          # time order within each file (an id could change slots)
        for at, slot, sid, i0, i1 in runs:
            f = self._file(sid, at)
            self._pad(sid, at)
            f.write(_prepare(part[slot, i0:i1], self.subtype))
            self._written[sid] += i1 - i0
        self._end = start + length
        self._close_idle()
        return {}

    def stop(self) -> None:
        files = getattr(self, "_files", {})
        for sid in getattr(self, "_written", {}):
            if sid not in files:               # closed while away: reopened to be padded to the end
                files[sid] = GrowingWav(self._path(sid), self._rate, 1, self.subtype, append=True)
            self._pad(sid, self._end)
            files.pop(sid).close()
        self._files = {}


def _direction_fields(x: float, y: float, z: float) -> dict:
    return {"x": round(x, 6), "y": round(y, 6), "z": round(z, 6),
            "azimuth": round(math.degrees(math.atan2(y, x)), 3),
            "elevation": round(math.degrees(math.asin(max(-1.0, min(1.0, z)))), 3)}


def format_frame(kind: str, frame: np.ndarray) -> dict:
    """One frame of a port as the JSON-lines fields for its kind."""
    if kind == "tracks":
        return {"sources": [{"id": int(r[0]), **_direction_fields(r[1], r[2], r[3]),
                             "activity": round(float(r[4]), 6)} for r in frame.tolist() if r[0] >= 0]}
    if kind == "potentials":
        return {"potentials": [{**_direction_fields(r[0], r[1], r[2]), "energy": round(float(r[3]), 6),
                                "probability": round(float(r[4]), 6)} for r in frame.tolist()]}
    data = frame.tolist() if not np.iscomplexobj(frame) else [frame.real.tolist(), frame.imag.tolist()]
    return {"data": data}


FAST_LINES = 4   # batches of fewer frames (live runs) are quicker through json.dumps: the same text
_ROWS = {
    "tracks": ("sources", '{"id": %d, "x": %s, "y": %s, "z": %s, "azimuth": %s, "elevation": %s, "activity": %s}'),
    "potentials": ("potentials", '{"x": %s, "y": %s, "z": %s, "azimuth": %s, "elevation": %s, "energy": %s, '
                                 '"probability": %s}'),
}


def _decimals(values: list[float], digits: int) -> list[str]:
    """``repr(round(v, digits))`` of each value (what ``json.dumps`` writes of it), for ``|v| < 1e9``.

    ``"%.6f"`` gives the digits of ``round(v, 6)`` (both round the exact binary value); without trailing
    zeros they are the shortest repr of that float, since with at most 15 significant digits no shorter
    decimal maps to the same double.  A kept ``"."`` at the end gets its ``0`` back in :func:`format_lines`.
    The few nonzero results below 1e-4, which repr writes as ``1.2e-05``, are redone with repr.
    """
    out = list(map(str.rstrip, map(f"%.{digits}f".__mod__, values), itertools.repeat("0")))
    if digits > 4 and values:
        a = np.abs(np.asarray(values))
        for i in np.flatnonzero((a > 0) & (a < 1.0001e-4)).tolist():
            out[i] = repr(round(values[i], digits))
    return out


def format_lines(kind: str, data: np.ndarray, frame0: int, t0: float, dt: float) -> str | None:
    """JSON lines of a batch of tracks or potentials, the same text as ``json.dumps`` of :func:`format_frame`.

    Parameters
    ----------
    kind : {"tracks", "potentials"}
    data : numpy.ndarray
        ``(T, S, 5)`` frames.
    frame0 : int
        Index of the first frame; its time is ``t0 + l dt`` seconds.

    Returns
    -------
    str or None
        The lines, each ending in a newline (empty for no frames); None when a value is not finite or too
        large (``>= 1e9``) for the fast formatting (the caller then encodes those frames one by one).
    """
    field, row_fmt = _ROWS[kind]
    t = data.shape[0]
    if t == 0:
        return ""
    if not (np.isfinite(data).all() and np.abs(data).max() < 1e9):
        return None
    if kind == "tracks":
        keep = data[..., 0] >= 0
        rows = data[keep]                                   # (R, 5), frame by frame in slot order
        counts = keep.sum(axis=1).tolist()
        ids = rows[:, 0].astype(np.int64).tolist()
        x, y, z, a = (rows[:, i].tolist() for i in (1, 2, 3, 4))
        extra = (_decimals(a, 6),)
    else:
        rows = data.reshape(-1, data.shape[-1])
        counts = [data.shape[1]] * t
        x, y, z, e, p = (rows[:, i].tolist() for i in range(5))
        extra = (_decimals(e, 6), _decimals(p, 6))
    # the directions' angles exactly as before: math's atan2/asin, degrees, one value at a time
    deg, atan2, asin = math.degrees, math.atan2, math.asin
    azimuth = [deg(atan2(v, u)) for u, v in zip(x, y)]
    elevation = [deg(asin(max(-1.0, min(1.0, w)))) for w in z]
    columns = (_decimals(x, 6), _decimals(y, 6), _decimals(z, 6), _decimals(azimuth, 3), _decimals(elevation, 3),
               *extra)
    formatted = [row_fmt % r for r in (zip(ids, *columns) if kind == "tracks" else zip(*columns))]
    times = _decimals([t0 + (frame0 + i) * dt for i in range(t)], 6)
    head = '{"frame": %d, "t": %s, "' + field + '": [%s]}'
    lines, at = [], 0
    for i, n in enumerate(counts):
        lines.append(head % (frame0 + i, times[i], ", ".join(formatted[at:at + n])))
        at += n
    text = "\n".join(lines) + "\n"
    return text.replace(".,", ".0,").replace(".}", ".0}")


class JsonlSink(Block):
    """Writes one JSON object per frame: ``{"frame": l, "t": seconds, ...}``.

    Tracks become ``"sources": [{id, x, y, z, azimuth, elevation, activity}]``
    (empty slots left out), potentials ``"potentials": [...]``, other kinds
    ``"data"``.  ``t`` is the centre of the analysis frame on the input timeline.
    Lines are whole and flushed every batch, so an interrupted run leaves a valid file.
    """

    cost = 0.4  # relative CPU per frame, for flowears.stages

    data = In(AnyType())
    path = Param(str, output="file", doc="output .jsonl file (relative paths go to the run's output folder)")

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        path = ctx.output_path(self.path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: IO[str] = path.open("w")
        self._kind = ctx.input_kinds.get("data", "any")
        hop = meta.hop or 1
        n = meta.frame_length or hop
        rate = meta.sample_rate or 1.0
        self._t0 = (hop - n / 2 - meta.delay) / rate
        self._dt = hop / rate
        self._frame = 0

    def process(self, data: np.ndarray) -> dict:
        t = data.shape[0]
        text = None
        if self._kind in _ROWS and data.ndim == 3 and data.shape[-1] == 5 and t >= FAST_LINES:
            text = format_lines(self._kind, data, self._frame, self._t0, self._dt)
        if text is None:
            lines = []
            for i in range(t):
                l = self._frame + i
                obj = {"frame": l, "t": round(self._t0 + l * self._dt, 6), **format_frame(self._kind, data[i])}
                lines.append(json.dumps(obj))
            text = "\n".join(lines) + "\n" if lines else ""
        self._frame += t
        if text:
            self._fh.write(text)
            self._fh.flush()
        return {}

    def stop(self) -> None:
        if getattr(self, "_fh", None) is not None:
            self._fh.close()
            self._fh = None
