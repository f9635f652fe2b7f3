"""Short-time Fourier transform and its inverse by overlap-add, each in one block.

The work is done by :mod:`flowears.blocks.dsp.transforms`, which the granular blocks of
:mod:`flowears.blocks.dsp.granular` call too: one implementation, two packagings.
"""

from __future__ import annotations

import numpy as np

from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.blocks import native
from flowears.blocks.dsp.transforms import (
    CHUNK,
    frame_stream,
    irfft_frames,
    live_rows,
    overlap_add,
    rfft_frames,
    zero_spectrum_is_zero_frame,
)
from flowears.blocks.dsp.windows import WINDOWS, analysis_window, synthesis_window
from flowears.blocks.native import address as _addr
from flowears.params import Param
from flowears.ports import In, Out, Samples, SourceAudio, SourceSpectra, Spectra


def framed_meta(meta: StreamMeta, where: str, frame: int, window: str) -> StreamMeta:
    """The metadata of a stream cut into frames of ``frame`` samples (``dsp.Stft``, ``dsp.Window``)."""
    hop = meta.hop
    if hop is None:
        raise BlockError("the input stream has no hop; connect a source")
    if frame % hop:
        raise BlockError(f"frame {frame} is not a multiple of the source's hop {hop} "
                         f"({meta.origins.get('hop', 'source')}); pick frame = k * hop")
    return meta.with_(f"{where} frame={frame}", frame_length=frame, window=window)


def synthesized_meta(meta: StreamMeta, where: str) -> StreamMeta:
    """The metadata of the samples overlap-added from frames (``dsp.Istft``, ``dsp.OverlapAdd``).

    The output lags the input by ``N - H`` samples: the last sample of a frame leaves with it, its
    first one ``N - H`` samples late.  Sinks read the delay to write output aligned with the input.
    """
    return meta.with_(where, delay=meta.delay + meta.frame_length - meta.hop)


class Stft(Block):
    """Frames the hop-sized sample stream, windows each frame and takes its FFT.

    Frame ``l`` covers input samples ``[(l+1) H - N, (l+1) H)`` (zeros before the
    start), so one spectrum leaves for every hop that arrives: ``X = rfft(w x)``.
    ``dsp.Window -> dsp.Fft`` gives the same spectra, bit for bit, with the frames on an edge;
    this block is the same code in one call, 5-20 % cheaper (docs/blocks/dsp.md).
    """

    cost = 1.0  # relative CPU per frame (flowears.stages): the unit: window and FFT of every channel

    samples = In(Samples("M", "H"))
    spectra = Out(Spectra("M", "K"))
    frame = Param(int, default=1024, ge=8, le=1 << 16, unit="samples", bind="N",
                  doc="frame length N (a multiple of the hop)")
    window = Param(str, default="power_complementary", choices=WINDOWS, doc="analysis window")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        return framed_meta(meta, self.type_name, self.frame, self.window)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"K": self.frame // 2 + 1}

    def start(self, ctx: RunContext) -> None:
        hop = ctx.sizes["H"]
        self._win = analysis_window(self.window, self.frame, hop).astype(np.float32)
        self._buf = np.zeros((ctx.sizes["M"], self.frame - hop), np.float32)
        self._work = np.empty((ctx.sizes["M"], CHUNK, self.frame))   # windowed frames, float64

    def process(self, samples: np.ndarray) -> dict[str, np.ndarray]:
        t, m, _ = samples.shape
        if t == 0:
            return {"spectra": np.zeros((0, m, self.frame // 2 + 1), np.complex64)}
        # dsp.Window then dsp.Fft, fused: the window product goes straight into the FFT's work array
        frames, self._buf = frame_stream(self._buf, samples)
        spectra = rfft_frames(frames, self._work, self._win)
        # (T, M, K) as a view of (M, T, K) memory, the layout the downstream blocks have always been given
        return {"spectra": spectra.transpose(1, 0, 2)}


class Istft(Block):
    """Inverse FFT, synthesis window and overlap-add: one hop of samples per spectrum.

    With the power-complementary window on both sides the output is the input
    delayed by ``N - H`` samples; the delay is carried in the stream metadata so
    sinks write output aligned with the input timeline.  ``dsp.Ifft -> dsp.OverlapAdd``
    gives the same samples, bit for bit, in two steps.
    """

    spectra = In(Spectra("C", "K"), doc="spectra of C channels")
    samples = Out(Samples("C", "H"))

    def derive(self, meta: StreamMeta) -> StreamMeta:
        if meta.frame_length is None or meta.hop is None:
            raise BlockError("the input has no frame length: connect spectra that come from a dsp.Stft")
        return synthesized_meta(meta, self.type_name)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"H": int(meta.hop)}

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        n, hop = meta.frame_length, meta.hop
        if ctx.sizes["K"] != n // 2 + 1:
            raise BlockError(f"K = {ctx.sizes['K']} does not match the frame length {n}")
        self._n = n
        self._syn = synthesis_window(analysis_window(meta.window or "power_complementary", n, hop), hop)
        self._syn = self._syn.astype(np.float32)
        self._acc = np.zeros((ctx.sizes["C"], n - hop), np.float32)
        # empty source slots (all +0 spectra) may skip the FFT when they give +0.0 samples
        self._skip_empty = zero_spectrum_is_zero_frame(n, self._syn)

    def process(self, spectra: np.ndarray) -> dict[str, np.ndarray]:
        # dsp.Ifft then dsp.OverlapAdd, fused: the synthesis window multiplies the inverse FFT in place
        t, c, _ = spectra.shape
        live = live_rows(spectra) if self._skip_empty else None
        if live is None:
            parts = irfft_frames(spectra, self._n)
        else:
            parts = irfft_frames(spectra.reshape(t * c, spectra.shape[-1])[live], self._n)
        lib = native.library()
        if lib is not None and parts.dtype == np.float32 and parts.flags.c_contiguous and self._acc.flags.c_contiguous:
            # the window and the overlap-add in one C call (_ola.c), the same float32 steps as below
            keep = self._acc.shape[1]
            h = self._n - keep
            out = np.empty((c, t + self._n // h - 1, h), np.float32)
            rows = None if live is None else np.ascontiguousarray(live, np.int64)
            native.check(lib.flowears_overlap_add(_addr(parts), None if rows is None else _addr(rows),
                                                  parts.shape[0] if rows is None else rows.size, _addr(self._syn),
                                                  _addr(self._acc), c, t, self._n, h, _addr(out)))
            samples, self._acc = out[:, :t].transpose(1, 0, 2), out[:, t:].reshape(c, keep).copy()
            return {"samples": samples}
        parts *= self._syn
        samples, self._acc = overlap_add(parts, self._acc, t, live)
        return {"samples": samples}                       # (T, C, H) view of channel-major samples


class SourceIstft(Istft):
    """Inverse STFT of per-source spectra (separated sources): one hop of audio per source slot.

    The same synthesis as :class:`Istft`, for the ``source_spectra`` kind; the rows stay in the
    slot order of the tracks, so ``io.SourceWavs`` can file each under its track id.
    """

    cost = 0.45  # relative CPU per frame (flowears.stages): inverse FFTs of the occupied slots only

    spectra = In(SourceSpectra("C", "K"), doc="per-source spectra, in the tracks' slot order")
    samples = Out(SourceAudio("C", "H"))
