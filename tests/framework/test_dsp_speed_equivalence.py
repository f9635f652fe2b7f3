"""dsp.Stft and dsp.SourceIstft give, bit for bit, the straightforward transforms they replaced; so do their
granular forms, dsp.Window -> dsp.Fft and dsp.Ifft -> dsp.OverlapAdd."""

import numpy as np
import pytest

from flowears.block import StreamMeta
from flowears.blocks.dsp import Fft, Ifft, OverlapAdd, SourceIstft, Stft, Window
from flowears.blocks.dsp.windows import analysis_window, synthesis_window
from flowears.testing import run_block


def reference_stft(x, n, h):
    """Frame l = samples [(l+1) h - n, (l+1) h), X = numpy.fft.rfft of the float32 window product."""
    m, total = x.shape
    w = analysis_window("power_complementary", n, h).astype(np.float32)
    padded = np.concatenate([np.zeros((m, n - h), np.float32), x], axis=1)
    frames = [padded[:, l * h:l * h + n] * w for l in range(total // h)]
    return np.stack([np.fft.rfft(f, axis=-1).astype(np.complex64) for f in frames])


def reference_istft(spectra, n, h):
    """One frame at a time: numpy's irfft in float32, synthesis window, added onto the carried samples."""
    syn = synthesis_window(analysis_window("power_complementary", n, h), h).astype(np.float32)
    acc = np.zeros((spectra.shape[1], n - h), np.float32)
    out = []
    for frame in spectra:
        y = np.fft.irfft(frame, n=n, axis=-1).astype(np.float32) * syn
        buf = np.concatenate([acc, np.zeros((spectra.shape[1], h), np.float32)], axis=1)
        buf += y
        out.append(buf[:, :h])
        acc = buf[:, h:]
    return np.stack(out)


@pytest.mark.parametrize("n,h", [(1024, 512), (256, 64)])
def test_stft_is_numpy_rfft_of_the_float32_window_product(n, h):
    rng = np.random.default_rng(0)
    x = (rng.standard_normal((3, 37 * h)) * 0.3).astype(np.float32)
    want = reference_stft(x, n, h)
    meta = StreamMeta(sample_rate=48000.0, hop=h)
    for batch in (1, 5, 37):
        got = run_block(Stft(frame=n), {"samples": x.reshape(3, 37, h).transpose(1, 0, 2)}, meta,
                        batch=batch)["spectra"]
        assert got.dtype == np.complex64
        assert got.tobytes() == np.ascontiguousarray(want).tobytes(), f"batch {batch}"


@pytest.mark.parametrize("n,h", [(1024, 512), (256, 64)])
@pytest.mark.parametrize("occupied", [0.2, 1.0])
def test_source_istft_with_empty_slots_is_the_frame_by_frame_synthesis(n, h, occupied):
    rng = np.random.default_rng(1)
    t, s, k = 41, 6, n // 2 + 1
    spectra = (rng.standard_normal((t, s, k)) + 1j * rng.standard_normal((t, s, k))).astype(np.complex64)
    spectra[rng.random((t, s)) > occupied] = 0            # empty slots: all +0
    spectra[3, 1] = -0.0                                  # a -0 spectrum is not skipped (its bits differ)
    spectra[7, 2, 5:] = 0                                 # partly zero: a real spectrum
    want = reference_istft(spectra, n, h)
    meta = StreamMeta(sample_rate=48000.0, hop=h, frame_length=n, window="power_complementary")
    for batch in (1, 4, t):
        got = run_block(SourceIstft(), {"spectra": spectra}, meta, batch=batch)["samples"]
        assert got.dtype == np.float32
        assert got.tobytes() == np.ascontiguousarray(want).tobytes(), f"batch {batch}"


@pytest.mark.parametrize("n,h", [(1024, 512), (256, 64)])
def test_window_then_fft_is_numpy_rfft_of_the_float32_window_product(n, h):
    rng = np.random.default_rng(0)
    x = (rng.standard_normal((3, 37 * h)) * 0.3).astype(np.float32)
    want = np.ascontiguousarray(reference_stft(x, n, h)).tobytes()
    meta = StreamMeta(sample_rate=48000.0, hop=h)
    fmeta = Window(frame=n).derive(meta)
    for batch in (1, 5, 37):
        frames = run_block(Window(frame=n), {"samples": x.reshape(3, 37, h).transpose(1, 0, 2)}, meta,
                           batch=batch)["frames"]
        got = run_block(Fft(), {"frames": frames}, fmeta, batch=batch)["spectra"]
        assert got.dtype == np.complex64
        assert got.tobytes() == want, f"batch {batch}"


@pytest.mark.parametrize("n,h", [(1024, 512), (256, 64)])
def test_ifft_then_overlap_add_is_the_frame_by_frame_synthesis(n, h):
    rng = np.random.default_rng(1)
    t, c, k = 41, 6, n // 2 + 1
    spectra = (rng.standard_normal((t, c, k)) + 1j * rng.standard_normal((t, c, k))).astype(np.complex64)
    spectra[rng.random((t, c)) > 0.5] = 0              # empty rows: Ifft skips them, the bits stay
    want = np.ascontiguousarray(reference_istft(spectra, n, h)).tobytes()
    meta = StreamMeta(sample_rate=48000.0, hop=h, frame_length=n, window="power_complementary")
    for batch in (1, 4, t):
        frames = run_block(Ifft(), {"spectra": spectra}, meta, batch=batch)["frames"]
        got = run_block(OverlapAdd(), {"frames": frames}, meta, batch=batch)["samples"]
        assert got.dtype == np.float32
        assert got.tobytes() == want, f"batch {batch}"
