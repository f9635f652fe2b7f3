"""One source for files and sound cards, so a graph's ``input`` argument can name either."""

from __future__ import annotations

from typing import Any

import numpy as np

from flowears.block import RunContext, Source, StreamMeta
from flowears.blocks.io.file_source import FORMATS, FileSource
from flowears.blocks.io.stream import InputStream
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import Out, Samples


def _is_device(value: str) -> bool:
    from flowears.devices import is_device_spec

    return is_device_spec(value)


class AudioInput(Source):
    """Reads a file, or captures a sound card live, depending on what ``input`` names.

    ``input`` is a file path (WAV, FLAC, ManyEars raw), ``demo``, or a device spec
    (``device:NAME``, ``profile:NAME``, ``alsa:PCM``, ``hw:C,D``... see docs/devices.md).
    Files run as fast as they can; devices run live, with the real-time report.
    It behaves exactly as ``io.FileSource`` or ``io.DeviceSource`` would, NaN and
    infinite samples included (``nonfinite``).
    """

    samples = Out(Samples("M", "H"))
    input = Param(str, doc="audio file, 'demo', or a sound-card spec such as device:NAME or profile:NAME")
    stream = Uses(InputStream)
    format = Param(str, default="auto", choices=FORMATS, doc="files: 'raw' for ManyEars int16 interleaved")
    channels = Param(int, default=None, ge=1, le=256, nullable=True, doc="files: channel count of a raw file")
    sample_rate = Param(float, default=None, gt=0, nullable=True, unit="Hz",
                        doc="raw files: their rate; devices: the rate to open (default: the profile's)")
    record = Param(str, default=None, nullable=True, output="file",
                   doc="devices: save the raw input to this WAV while running")
    device_options = Param(dict, default={}, fields="flowears.blocks.io.device:DeviceSource",
                           exclude=("device", "array", "hop", "sample_rate", "record", "duration", "nonfinite"),
                           doc="devices: more io.DeviceSource parameters (buffer, profile, ...)")

    def __init__(self, **values: Any) -> None:
        super().__init__(**values)
        resolve = values.get("_resolve")
        if _is_device(self.input):
            from flowears.blocks.io.device import DeviceSource

            extra = {k: v for k, v in (("sample_rate", self.sample_rate), ("record", self.record)) if v is not None}
            self.inner: Source = DeviceSource(_resolve=resolve, device=self.input, **self.stream.asdict(),
                                              **{**extra, **self.device_options})
        else:
            self.inner = FileSource(_resolve=resolve, path=self.input, **self.stream.asdict(), format=self.format,
                                    channels=self.channels, sample_rate=self.sample_rate)
        self.live = bool(getattr(self.inner, "live", False))

    def derive(self, meta: StreamMeta) -> StreamMeta:
        return self.inner.derive(meta)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return self.inner.sizes(meta)

    def start(self, ctx: RunContext) -> None:
        self.inner.ctx = ctx
        self.inner.start(ctx)

    def read(self, max_frames: int) -> dict[str, np.ndarray] | None:
        return self.inner.read(max_frames)

    @property
    def input_file(self):
        """The file read, or ``None`` for a sound card."""
        return getattr(self.inner, "input_file", None)

    @property
    def samples_read(self) -> int:
        return self.inner.samples_read

    @property
    def exhausted(self) -> bool:
        return self.inner.exhausted

    @property
    def repaired_samples(self) -> int:
        """Non-finite samples set to 0 so far (``nonfinite: zero``)."""
        return self.inner.repaired_samples

    @property
    def input_warnings(self) -> list[str]:
        """What is wrong with the input without stopping the run (files only; a truncated data chunk...)."""
        return list(getattr(self.inner, "input_warnings", []))

    def status(self) -> dict:
        return self.inner.status() if hasattr(self.inner, "status") else {}

    def reset(self) -> None:
        self.inner.reset()

    def stop(self) -> None:
        self.inner.stop()
