"""numpy.fft in the STFT gives scipy.fft's bits (the STFT dropped scipy.fft for its import time)."""

import numpy as np
import pytest
import scipy.fft

from flowears.blocks.dsp.transforms import CHUNK, irfft_frames, rfft_frames


@pytest.mark.parametrize("m,t,n", [(8, 1, 1024), (8, 8, 1024), (16, 3, 512), (2, 5, 2048)])
def test_rfft_and_irfft_bits_equal_scipy(m: int, t: int, n: int) -> None:
    rng = np.random.default_rng(n + t)
    frames = rng.standard_normal((m, t, n)).astype(np.float32)
    window = np.hanning(n).astype(np.float32)
    got = rfft_frames(frames, np.empty((m, CHUNK, n)), window)
    windowed = np.multiply(frames, window, dtype=np.float32).astype(np.float64)
    assert np.array_equal(got, scipy.fft.rfft(windowed, axis=-1).astype(np.complex64))
    back = irfft_frames(got, n)
    assert back.dtype == np.float32
    assert np.array_equal(back, scipy.fft.irfft(got, n=n, axis=-1))
