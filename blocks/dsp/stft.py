"""Short-time Fourier transform and its inverse by overlap-add."""

from __future__ import annotations

import numpy as np
import scipy.fft

from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.blocks.dsp.windows import WINDOWS, analysis_window, synthesis_window
from flowears.params import Param
from flowears.ports import In, Out, Samples, SourceAudio, SourceSpectra, Spectra

CHUNK = 8   # frames per FFT call of Stft: its float64 work arrays (M x CHUNK x N) stay in the L2 cache


class Stft(Block):
    """Frames the hop-sized sample stream, windows each frame and takes its FFT.

    Frame ``l`` covers input samples ``[(l+1) H - N, (l+1) H)`` (zeros before the
    start), so one spectrum leaves for every hop that arrives: ``X = rfft(w x)``.
    """

    cost = 1.0  # relative CPU per frame (flowears.stages): the unit: window and FFT of every channel

    samples = In(Samples("M", "H"))
    spectra = Out(Spectra("M", "K"))
    frame = Param(int, default=1024, ge=8, le=1 << 16, unit="samples", bind="N",
                  doc="frame length N (a multiple of the hop)")
    window = Param(str, default="power_complementary", choices=WINDOWS, doc="analysis window")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        hop = meta.hop
        if hop is None:
            raise BlockError("the input stream has no hop; connect a source")
        if self.frame % hop:
            raise BlockError(f"frame {self.frame} is not a multiple of the source's hop {hop} "
                             f"({meta.origins.get('hop', 'source')}); pick frame = k * hop")
        where = f"{self.type_name} frame={self.frame}"
        return meta.with_(where, frame_length=self.frame, window=self.window)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"K": self.frame // 2 + 1}

    def start(self, ctx: RunContext) -> None:
        hop = ctx.sizes["H"]
        self._hop = hop
        self._win = analysis_window(self.window, self.frame, hop).astype(np.float32)
        self._buf = np.zeros((ctx.sizes["M"], self.frame - hop), np.float32)
        self._frames = np.empty((ctx.sizes["M"], CHUNK, self.frame))   # windowed frames, float64

    def process(self, samples: np.ndarray) -> dict[str, np.ndarray]:
        t, m, h = samples.shape
        n = self.frame
        keep = n - h
        if t == 0:
            return {"spectra": np.zeros((0, m, n // 2 + 1), np.complex64)}
        # One contiguous signal of the history plus the new hops, then strided frames over it.
        signal = np.empty((m, keep + t * h), np.float32)
        signal[:, :keep] = self._buf
        signal[:, keep:].reshape(m, t, h)[...] = samples.transpose(1, 0, 2)
        s0, s1 = signal.strides
        frames = np.lib.stride_tricks.as_strided(signal, (m, t, n), (s0, h * s1, s1), writeable=False)  # (M, T, N)
        # The window product rounded to float32 (as X = rfft(w x) of float32 frames), stored as float64: the
        # double-precision FFT of exactly those values, cast to complex64, is what numpy.fft.rfft gives for
        # float32 input (it computes in double), about twice as fast.  A few frames at a time, so that the
        # double-precision arrays stay in the processor's cache.
        spectra = np.empty((m, t, n // 2 + 1), np.complex64)
        for lo in range(0, t, CHUNK):
            hi = min(t, lo + CHUNK)
            windowed = np.multiply(frames[:, lo:hi], self._win, out=self._frames[:, :hi - lo], dtype=np.float32)
            np.copyto(spectra[:, lo:hi], scipy.fft.rfft(windowed, axis=-1), casting="same_kind")
        self._buf = signal[:, signal.shape[1] - keep:].copy()
        # (T, M, K) as a view of (M, T, K) memory, the layout the downstream blocks have always been given
        return {"spectra": spectra.transpose(1, 0, 2)}


class Istft(Block):
    """Inverse FFT, synthesis window and overlap-add: one hop of samples per spectrum.

    With the power-complementary window on both sides the output is the input
    delayed by ``N - H`` samples; the delay is carried in the stream metadata so
    sinks write output aligned with the input timeline.
    """

    spectra = In(Spectra("C", "K"), doc="spectra of C channels")
    samples = Out(Samples("C", "H"))

    def derive(self, meta: StreamMeta) -> StreamMeta:
        if meta.frame_length is None or meta.hop is None:
            raise BlockError("the input has no frame length: connect spectra that come from a dsp.Stft")
        return meta.with_(self.type_name, delay=meta.delay + meta.frame_length - meta.hop)

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"H": int(meta.hop)}

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        n, hop = meta.frame_length, meta.hop
        if ctx.sizes["K"] != n // 2 + 1:
            raise BlockError(f"K = {ctx.sizes['K']} does not match the frame length {n}")
        self._n, self._hop = n, hop
        self._syn = synthesis_window(analysis_window(meta.window or "power_complementary", n, hop), hop)
        self._syn = self._syn.astype(np.float32)
        self._acc = np.zeros((ctx.sizes["C"], n - hop), np.float32)
        # what an all-zero spectrum gives (+0.0 everywhere for pocketfft): then empty source slots skip the FFT
        self._zero_frame = scipy.fft.irfft(np.zeros((1, n // 2 + 1), np.complex64), n=n, axis=-1)[0] * self._syn

    def process(self, spectra: np.ndarray) -> dict[str, np.ndarray]:
        return {"samples": self._synthesize(spectra)}

    def _synthesize(self, spectra: np.ndarray) -> np.ndarray:
        t, c, _ = spectra.shape
        n, h = self._n, self._hop
        k = n // h
        # Overlap-add in hop segments: out[s] = sum over i of frame (s - i)'s segment i, summed oldest first
        # (i = k-1 down to 0) onto zeros and the carried partial sums, as it would be one frame at a time:
        # bit-identical for any T.  Channel-major, so that each channel's samples are contiguous (as the
        # sinks write them).
        out = np.zeros((c, t + k - 1, h), np.float32)
        out[:, : k - 1] = self._acc.reshape(c, k - 1, h)
        live = self._live_rows(spectra)
        if live is None:
            parts = self._frames(spectra).reshape(t, c, k, h)
            for i in reversed(range(k)):
                out[:, i: i + t] += parts[:, :, i].transpose(1, 0, 2)
        else:
            # Only the rows with a spectrum: an empty slot's frame is +0.0 throughout, and adding +0.0 to a
            # sum that starts from +0.0 changes no bit, so leaving it out gives the same samples.
            frame, slot = np.divmod(live, c)
            rows = spectra.reshape(t * c, spectra.shape[-1])[live]
            parts = scipy.fft.irfft(rows, n=n, axis=-1)
            parts *= self._syn
            parts = parts.reshape(-1, k, h)
            for i in reversed(range(k)):
                out[slot, frame + i] += parts[:, i]
        self._acc = out[:, t:].reshape(c, n - h).copy()
        return out[:, :t].transpose(1, 0, 2)                 # (T, C, H) view of channel-major samples

    def _live_rows(self, spectra: np.ndarray) -> np.ndarray | None:
        """Flat indices (frame * C + slot) of the rows that are not all +0, or None to transform them all."""
        t, c, k = spectra.shape
        if spectra.dtype != np.complex64 or self._zero_frame.view(np.uint32).any():
            return None
        rows = np.ascontiguousarray(spectra).reshape(t * c, k)
        live = np.flatnonzero(rows.view(np.uint64).any(axis=1))   # any bit set: not an empty slot's +0 spectrum
        return None if live.size > 0.75 * t * c else live

    def _frames(self, spectra: np.ndarray) -> np.ndarray:
        """Synthesis-windowed inverse FFTs ``(T, C, N)`` float32."""
        if spectra.dtype != np.complex64:
            return np.fft.irfft(spectra, n=self._n, axis=-1).astype(np.float32) * self._syn
        # irfft of complex64 in single precision (numpy.fft.irfft does the same for complex64: same values,
        # and each row's values do not depend on the other rows of the call)
        frames = scipy.fft.irfft(spectra, n=self._n, axis=-1)
        frames *= self._syn
        return frames


class SourceIstft(Istft):
    """Inverse STFT of per-source spectra (separated sources): one hop of audio per source slot.

    The same synthesis as :class:`Istft`, for the ``source_spectra`` kind; the rows stay in the
    slot order of the tracks, so ``io.SourceWavs`` can file each under its track id.
    """

    cost = 0.45  # relative CPU per frame (flowears.stages): inverse FFTs of the occupied slots only

    spectra = In(SourceSpectra("C", "K"), doc="per-source spectra, in the tracks' slot order")
    samples = Out(SourceAudio("C", "H"))
