"""The STFT and its inverse in steps: ``dsp.Window -> dsp.Fft`` and ``dsp.Ifft -> dsp.OverlapAdd``.

Chained, they give bit for bit what ``dsp.Stft`` and ``dsp.Istft`` give (the same functions of
:mod:`flowears.blocks.dsp.transforms` do the work), with the frames in between on an edge: a block
may change the frames (another window, a gate) or the spectra between the FFT and what follows.
"""

from __future__ import annotations

import numpy as np

from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.blocks.dsp.stft import framed_meta, synthesized_meta
from flowears.blocks.dsp.transforms import (
    CHUNK,
    frame_stream,
    irfft_frames,
    live_rows,
    overlap_add,
    rfft_frames,
    window_frames,
    zero_spectrum_is_zero_frame,
)
from flowears.blocks.dsp.windows import WINDOWS, analysis_window, synthesis_window
from flowears.params import Param
from flowears.ports import Frames, In, Out, Samples, Spectra


class Window(Block):
    """Cuts the hop-sized sample stream into frames of N samples and windows each (w x).

    Frame ``l`` covers input samples ``[(l+1) H - N, (l+1) H)`` (zeros before the start), so one
    frame leaves for every hop that arrives.  The first half of ``dsp.Stft``; feed ``dsp.Fft``.
    The window's name travels in the stream metadata, so ``dsp.OverlapAdd`` (or ``dsp.Istft``)
    downstream synthesizes with its dual.
    """

    cost = 0.25  # relative CPU per frame (flowears.stages): one multiply per sample of each frame

    samples = In(Samples("M", "H"))
    frames = Out(Frames("M", "N"), doc="windowed frames w x, float32")
    frame = Param(int, default=1024, ge=8, le=1 << 16, unit="samples", bind="N",
                  doc="frame length N (a multiple of the hop)")
    window = Param(str, default="power_complementary", choices=WINDOWS, doc="analysis window")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        return framed_meta(meta, self.type_name, self.frame, self.window)

    def start(self, ctx: RunContext) -> None:
        hop = ctx.sizes["H"]
        self._win = analysis_window(self.window, self.frame, hop).astype(np.float32)
        self._buf = np.zeros((ctx.sizes["M"], self.frame - hop), np.float32)

    def process(self, samples: np.ndarray) -> dict[str, np.ndarray]:
        t, m, _ = samples.shape
        if t == 0:
            return {"frames": np.zeros((0, m, self.frame), np.float32)}
        frames, self._buf = frame_stream(self._buf, samples)
        # (T, M, N) as a view of (M, T, N) memory: dsp.Fft transforms it channel-major without a copy
        return {"frames": window_frames(frames, self._win).transpose(1, 0, 2)}


class Fft(Block):
    """One-sided FFT of every frame, X = rfft(x): K = N/2 + 1 bins.

    Computed in double precision from the float32 frames and rounded to complex64, as
    ``numpy.fft.rfft`` does for float32 input.  The second half of ``dsp.Stft``: after
    ``dsp.Window`` it gives the same spectra, bit for bit.
    """

    cost = 0.75  # relative CPU per frame (flowears.stages): the FFT of every channel

    frames = In(Frames("M", "N"), doc="frames of N samples, windowed (from dsp.Window)")
    spectra = Out(Spectra("M", "K"))

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        # K from the stream's frame length; without one (frames not from dsp.Window) K stays unknown
        # and the check says so, after any error about what was connected
        return {"K": meta.frame_length // 2 + 1} if meta.frame_length else {}

    def start(self, ctx: RunContext) -> None:
        n = ctx.sizes["N"]
        if n != ctx.meta.frame_length:
            raise BlockError(f"the frames have N = {n} samples but the stream's frame length is "
                             f"{ctx.meta.frame_length}")
        self._n = n
        self._work = np.empty((ctx.sizes["M"], CHUNK, n))   # frames as float64

    def process(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        t, m, n = frames.shape
        if t == 0:
            return {"spectra": np.zeros((0, m, n // 2 + 1), np.complex64)}
        spectra = rfft_frames(frames.transpose(1, 0, 2), self._work)
        # (T, M, K) as a view of (M, T, K) memory, the layout dsp.Stft gives
        return {"spectra": spectra.transpose(1, 0, 2)}


class Ifft(Block):
    """Inverse FFT of every one-sided spectrum: frames of N samples (the stream's frame length).

    complex64 spectra are transformed in single precision.  The frames are not windowed:
    ``dsp.OverlapAdd`` applies the synthesis window.  The first half of ``dsp.Istft``.
    """

    cost = 0.5  # relative CPU per frame (flowears.stages): the inverse FFT of every channel

    spectra = In(Spectra("C", "K"), doc="spectra of C channels")
    frames = Out(Frames("C", "N"), doc="inverse FFTs, float32, not yet synthesis-windowed")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        if meta.frame_length is None:
            raise BlockError("the input has no frame length: connect spectra that come from a dsp.Fft "
                             "or a dsp.Stft")
        return meta

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"N": int(meta.frame_length)}

    def start(self, ctx: RunContext) -> None:
        n = ctx.meta.frame_length
        if ctx.sizes["K"] != n // 2 + 1:
            raise BlockError(f"K = {ctx.sizes['K']} does not match the frame length {n}")
        self._n = n
        self._skip_empty = zero_spectrum_is_zero_frame(n)   # all +0 rows give +0.0 frames: no FFT needed

    def process(self, spectra: np.ndarray) -> dict[str, np.ndarray]:
        t, c, k = spectra.shape
        live = live_rows(spectra) if self._skip_empty else None
        if live is None:
            return {"frames": irfft_frames(spectra, self._n)}
        frames = np.zeros((t, c, self._n), np.float32)
        frames.reshape(t * c, self._n)[live] = irfft_frames(spectra.reshape(t * c, k)[live], self._n)
        return {"frames": frames}


class OverlapAdd(Block):
    """Synthesis window and overlap-add: one hop of samples out per frame in.

    The synthesis window is the dual of the analysis window, so that analysis times synthesis
    overlap-adds to one: ``dsp.Window -> dsp.Fft -> dsp.Ifft -> dsp.OverlapAdd`` gives the input
    back, ``N - H`` samples late (the delay is carried in the stream metadata, so sinks write output
    aligned with the input).  The second half of ``dsp.Istft``: after ``dsp.Ifft`` it gives the
    same samples, bit for bit.
    """

    cost = 0.4  # relative CPU per frame (flowears.stages): a multiply and N / H adds per sample

    frames = In(Frames("C", "N"), doc="frames of C channels (from dsp.Ifft)")
    samples = Out(Samples("C", "H"))
    window = Param(str, default=None, nullable=True, choices=WINDOWS,
                   doc="analysis window of the frames, whose dual synthesizes them "
                       "(default: the stream's, set by dsp.Window or dsp.Stft)")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        if meta.frame_length is None or meta.hop is None:
            raise BlockError("the input has no frame length: connect frames that come from a dsp.Ifft "
                             "or a dsp.Window")
        if meta.frame_length % meta.hop:
            raise BlockError(f"the frame length {meta.frame_length} is not a multiple of the hop {meta.hop}")
        self._synthesis(meta)     # a window that cannot be inverted at this hop is a check error
        return synthesized_meta(meta, self.type_name)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"H": int(meta.hop)}

    def _synthesis(self, meta: StreamMeta) -> np.ndarray:
        n, hop = meta.frame_length, meta.hop
        name = self.window or meta.window or "power_complementary"
        return synthesis_window(analysis_window(name, n, hop), hop).astype(np.float32)

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        if ctx.sizes["N"] != meta.frame_length:
            raise BlockError(f"the frames have N = {ctx.sizes['N']} samples but the stream's frame length is "
                             f"{meta.frame_length}")
        self._syn = self._synthesis(meta)
        self._acc = np.zeros((ctx.sizes["C"], meta.frame_length - meta.hop), np.float32)

    def process(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        # a new array: the frames may feed other blocks too
        samples, self._acc = overlap_add(np.multiply(frames, self._syn), self._acc, frames.shape[0])
        return {"samples": samples}
