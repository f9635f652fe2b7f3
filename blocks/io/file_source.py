"""Reading audio files: WAV/FLAC/OGG through soundfile, and the ManyEars "raw" format."""

from __future__ import annotations

import io
import struct
import sys
from pathlib import Path
from typing import Any

import numpy as np
import soundfile as sf

from flowears.block import BlockError, RunContext, Source, StreamMeta
from flowears.blocks.io.nonfinite import FiniteGuard
from flowears.blocks.io.stream import InputStream
from flowears.blocks.io.wavheader import STREAMING, DataChunk, data_chunk
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import Out, Samples

FORMATS = ("auto", "raw")
AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".aiff", ".aif", ".raw", ".pcm")


def demo_input() -> Path:
    """The embedded demo recording (generated once from ``tests/scenes/static.yaml``)."""
    try:
        from flowears.sim import demo_input as make
    except ImportError as exc:
        raise BlockError(f"the demo input needs the simulator ({exc}); pip install pyroomacoustics") from None
    return Path(make())


def shown(path: Path) -> str:
    """A path as messages show it: relative to the working folder when inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except (ValueError, OSError):
        return str(path)


def _folder_hint(folder: Path) -> str:
    """What to give instead of a folder: its scene's mixture, or one of its audio files."""
    try:
        audio = sorted(p for p in folder.iterdir() if p.suffix.lower() in AUDIO_SUFFIXES and p.is_file())
    except OSError:
        audio = []
    if (folder / "truth.json").is_file() and audio:
        mix = next((p for p in audio if p.name == "mixture.wav"), audio[0])
        return f"it holds a scene (truth.json): give its recording, e.g. -a input={shown(mix)}"
    if audio:
        more = f" (and {len(audio) - 3} more)" if len(audio) > 3 else ""
        return (f"it holds {', '.join(p.name for p in audio[:3])}{more}: give one of them, e.g. "
                f"-a input={shown(audio[0])}")
    return "it holds no audio file (.wav, .flac, .ogg, .raw); give an audio file, e.g. -a input=PATH"


class _HeaderFixed(io.RawIOBase):
    """A WAV file read with the 4 bytes of its data chunk size replaced (an unfinished header)."""

    def __init__(self, path: Path, offset: int, size: int) -> None:
        super().__init__()
        self._f = open(path, "rb")  # noqa: SIM115 - closed with this object
        self._at, self._patch = offset, struct.pack("<I", size)

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, pos: int, whence: int = 0) -> int:
        return self._f.seek(pos, whence)

    def tell(self) -> int:
        return self._f.tell()

    def readinto(self, buf: Any) -> int:
        p = self._f.tell()
        n = self._f.readinto(buf)
        lo, hi = max(p, self._at), min(p + n, self._at + 4)
        if lo < hi:
            memoryview(buf).cast("B")[lo - p:hi - p] = self._patch[lo - self._at:hi - self._at]
        return n

    def close(self) -> None:
        self._f.close()
        super().close()


def _trailing_chunk(path: Path, chunk: DataChunk) -> bool:
    """Whether the bytes after an empty data chunk are another chunk (then the file really is empty)."""
    with open(path, "rb") as f:
        f.seek(path.stat().st_size - chunk.present)
        hdr = f.read(8)
    return (len(hdr) == 8 and all(32 <= c < 127 for c in hdr[:4])
            and struct.unpack("<I", hdr[4:])[0] <= chunk.present - 8)


class FileSource(Source):
    """Reads a multichannel audio file and emits it one hop at a time.

    ``path: demo`` is the embedded demo (the paper's static two-speaker scene,
    simulated once and cached).  ``format: raw`` reads ManyEars recordings:
    interleaved signed 16-bit little-endian samples, ``channels`` and
    ``sample_rate`` given.  The last partial hop is padded with zeros.

    Every block read is checked for NaN and infinite samples: an error naming
    the channel and time, or with ``nonfinite: zero`` they become 0 and are
    counted (:attr:`repaired_samples`).  A WAV whose header claims more audio
    than the file holds (an interrupted recording) is read to its end, and one
    whose header was never finished (0 bytes of audio declared, audio after
    it) is read whole; both with a warning (:attr:`input_warnings`).
    """

    samples = Out(Samples("M", "H"))
    path = Param(str, doc="audio file (WAV, FLAC, OGG, or raw with format: raw), or 'demo'")
    format = Param(str, default="auto", choices=FORMATS, doc="'raw' for ManyEars int16 interleaved files")
    channels = Param(int, default=None, ge=1, le=256, nullable=True, doc="channel count of a raw file")
    sample_rate = Param(float, default=None, gt=0, nullable=True, unit="Hz", doc="sample rate of a raw file")
    stream = Uses(InputStream)

    @property
    def input_file(self) -> Path:
        """The file read (the demo's cached recording for ``demo``)."""
        return self._resolve()

    @property
    def repaired_samples(self) -> int:
        """Non-finite samples set to 0 so far (``nonfinite: zero``; always 0 with ``error``)."""
        guard = getattr(self, "_guard", None)
        return guard.repaired if guard is not None else 0

    @property
    def input_warnings(self) -> list[str]:
        """What is wrong with the file without stopping the run (a truncated data chunk...)."""
        return list(self._inspect()[4])

    def _resolve(self) -> Path:
        if self.path == "demo":
            return demo_input()
        found = self.find_file(self.path)
        if found is not None and Path(found).is_dir():
            raise BlockError(f"input {self.path!r} is a folder, not an audio file; {_folder_hint(Path(found))}")
        if found is None or not found.is_file():
            raise BlockError(f"input file {self.path!r} not found (looked beside the graph file, in the working "
                             f"folder and in the flowears folder); give an existing file, e.g. -a input=PATH")
        return found

    def _is_raw(self, path: Path) -> bool:
        return self.format == "raw" or (self.format == "auto" and path.suffix.lower() in (".raw", ".pcm"))

    def _inspect(self) -> tuple[Path, float, int, int, list[str], int | None]:
        """``(path, rate, channels, frames, warnings, fixed)``, read once (a check reads a header once).

        ``fixed`` is the offset of a data chunk size to read as "to the end of the file" (an unfinished
        header), else ``None``.
        """
        key = (self.path, self.format, self.channels, self.sample_rate)
        cached = getattr(self, "_inspected", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        path = self._resolve()
        warnings: list[str] = []
        fixed = None
        name = shown(path)
        if self._is_raw(path):
            if self.channels is None or self.sample_rate is None:
                raise BlockError(f"{path}: a raw file needs channels and sample_rate parameters "
                                 f"(ManyEars recordings: channels 8, sample_rate 48000)")
            info = (float(self.sample_rate), int(self.channels), path.stat().st_size // (2 * self.channels))
        else:
            chunk = data_chunk(path)
            if chunk is not None and chunk.unfinished and not _trailing_chunk(path, chunk):
                fixed = path.stat().st_size - chunk.present - 4
                have = chunk.seconds(chunk.present)
                warnings.append(f"{name}: the header says 0 s of audio but {have:.2f} s follow it (a header "
                                f"never finished: the recording was killed or cut off); reading the "
                                f"{have:.2f} s present")
            try:
                with sf.SoundFile(_HeaderFixed(path, fixed, STREAMING) if fixed else str(path)) as f:
                    info = (float(f.samplerate), int(f.channels), int(f.frames))
            except (sf.LibsndfileError, RuntimeError, TypeError, ValueError) as exc:
                why = "the file is empty" if path.stat().st_size == 0 else \
                    str(getattr(exc, "error_string", "") or exc).strip().rstrip(".")
                raise BlockError(f"{name}: cannot read as audio ({why}); for ManyEars .raw files set "
                                 f"format: raw, channels and sample_rate") from None
            if chunk is not None and chunk.truncated:
                have = info[2] / info[0]
                # libsndfile counted the frames in the bytes present: the header's figure at the same rate
                said = have * chunk.declared / chunk.present if info[2] else chunk.seconds(chunk.declared)
                warnings.append(f"{name}: the header says {said:.2f} s of audio but "
                                f"the file holds {have:.2f} s (truncated, e.g. an interrupted recording); "
                                f"reading the {have:.2f} s present")
            if self.channels is not None and self.channels != info[1]:
                raise BlockError(f"{path} has {info[1]} channels, but channels: {self.channels} was given")
        result = (path, *info, warnings, fixed)
        self._inspected = (key, result)
        return result

    def _info(self) -> tuple[Path, float, int, int]:
        return self._inspect()[:4]

    def _warn(self) -> None:
        """Print the file's warnings once per source: at check time, or when the run starts."""
        if not getattr(self, "_warned", False):
            self._warned = True
            for text in self._inspect()[4]:
                print(f"flowears: warning: {text}", file=sys.stderr)

    def derive(self, meta: StreamMeta) -> StreamMeta:
        path, fs, channels, frames = self._info()
        self._warn()
        if self.duration is not None:
            frames = min(frames, int(round(self.duration * fs)))
        if self.array is not None and self.array.count != channels:
            raise BlockError(f"{path} has {channels} channels but the array {self.array.name!r} has "
                             f"{self.array.count} microphones; give the matching array file")
        where = f"file {path.name}"
        self._shape = (channels, frames, fs)
        return StreamMeta().with_(where, sample_rate=fs, hop=self.hop, delay=0,
                                  total_frames=-(-frames // self.hop)).with_(
            f"parameter array of {self.type_name}", array=self.array)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"M": self._info()[2]}

    def start(self, ctx: RunContext) -> None:
        path, fs, channels, frames = self._info()
        self._warn()
        if self.duration is not None:
            frames = min(frames, int(round(self.duration * fs)))
        self._frames_total, self._channels = frames, channels
        self._samples_read = 0
        self._raw = None
        self._sf = None
        self._path = path
        self._name = shown(path)
        self._guard = FiniteGuard(self.nonfinite, fs)
        if self._is_raw(path):
            self._raw = np.memmap(path, dtype="<i2", mode="r", shape=(frames, channels))
        else:
            fixed = self._inspect()[5]
            self._sf = sf.SoundFile(_HeaderFixed(path, fixed, STREAMING) if fixed else str(path))
        if ctx.report is not None and self.path == "demo":
            print(f"input: demo recording {path}", file=sys.stderr)

    @property
    def exhausted(self) -> bool:
        """Whether the last sample of the file (or of ``duration``) has been read."""
        return getattr(self, "_frames_total", None) is not None and self._samples_read >= self._frames_total

    def read(self, max_frames: int) -> dict[str, np.ndarray] | None:
        left = self._frames_total - self._samples_read
        if left <= 0:
            return None
        n = min(left, max_frames * self.hop)
        if self._raw is not None:  # int16: always finite
            block = np.asarray(self._raw[self._samples_read:self._samples_read + n], np.float32) / 32768.0
        else:
            try:
                block = self._sf.read(n, dtype="float32", always_2d=True)
            except (sf.LibsndfileError, RuntimeError) as exc:
                why = str(getattr(exc, "error_string", "") or exc).strip().rstrip(".")
                raise BlockError(f"{self._name}: reading failed at {self._samples_read / self._guard.rate:.3f} s "
                                 f"({why}); the file is damaged or cut short") from None
            n = block.shape[0]
            if n == 0:
                return None
            name = self.ctx.block_id if self.ctx is not None else "src"
            block = self._guard.check(block, self._samples_read, self._name, f"--set {name}.nonfinite=zero")
        self._samples_read += n
        t = -(-n // self.hop)
        out = np.zeros((t * self.hop, self._channels), np.float32)
        out[:n] = block
        return {"samples": out.reshape(t, self.hop, self._channels).transpose(0, 2, 1)}

    def stop(self) -> None:
        if self._sf is not None:
            self._sf.close()
            self._sf = None
        guard = getattr(self, "_guard", None)  # kept: repaired_samples is read after the run
        said = guard.summary(self._name) if guard is not None else ""
        if said and getattr(self.ctx, "report", None) is not None:
            print(f"flowears: {said}", file=sys.stderr)
        self._raw = None

    def reset(self) -> None:
        self.stop()
        if self.ctx is not None:
            self.start(self.ctx)
