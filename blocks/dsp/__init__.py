"""Signal-processing blocks: STFT and inverse STFT (whole, or in steps), gain, channel selection."""

from flowears.blocks.dsp.basic import Gain, SelectChannels
from flowears.blocks.dsp.granular import Fft, Ifft, OverlapAdd, Window
from flowears.blocks.dsp.stft import Istft, SourceIstft, Stft

__all__ = ["Stft", "Istft", "SourceIstft", "Window", "Fft", "Ifft", "OverlapAdd", "Gain", "SelectChannels"]
