"""Input and output blocks: files, per-source WAVs, JSON lines (and sound cards)."""

from flowears.lazy import lazy_attributes

# a block's module is imported when a graph names the block: a run imports only what its graph uses
_WHERE = {
    "AudioInput": "audio_input",
    "FileSource": "file_source",
    "WavSink": "sinks",
    "SourceWavs": "sinks",
    "JsonlSink": "sinks",
    "DeviceSource": "device",
    "DeviceSink": "device",
}
__getattr__ = lazy_attributes("flowears.blocks.io", _WHERE)

__all__ = list(_WHERE)
