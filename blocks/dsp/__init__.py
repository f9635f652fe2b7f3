"""Signal-processing blocks: STFT and inverse STFT (whole, or in steps), gain, channel selection."""

from flowears.lazy import lazy_attributes

# a block's module is imported when a graph names the block: a run imports only what its graph uses
_WHERE = {
    "Stft": "stft",
    "Istft": "stft",
    "SourceIstft": "stft",
    "Window": "granular",
    "Fft": "granular",
    "Ifft": "granular",
    "OverlapAdd": "granular",
    "Gain": "basic",
    "SelectChannels": "basic",
}
__getattr__ = lazy_attributes("flowears.blocks.dsp", _WHERE)

__all__ = list(_WHERE)
