"""The post-filter's scipy-free pieces give scipy's bits: the shipped exp1 table and the Hann average."""

import numpy as np
import pytest
import scipy.special
from scipy.ndimage import convolve1d

from flowears.blocks import native
from flowears.blocks.sep.postfilter import HalfExp1, half_exp1_table, hann_weights, smooth, symmetric_average


def test_shipped_table_is_scipys() -> None:
    u = np.linspace(np.log(1e-12), np.log(40.0), 2048)
    f, df = half_exp1_table(u)
    h = HalfExp1()
    assert np.array_equal(h.f, f) and np.array_equal(h.df, df)
    assert np.array_equal(f[:-1], (0.5 * scipy.special.exp1(np.exp(u[:-1]))).astype(np.float32))
    other = HalfExp1(points=1024)              # other grids are built with scipy
    assert other.f.shape == (1024,) and other.last == 1023


@pytest.mark.parametrize("kernel", ["C", "numpy"])
@pytest.mark.parametrize("length", [5, 31, 63, 255])
@pytest.mark.parametrize("shape", [(1, 513), (3, 4, 513), (2, 129), (12, 1025)])
def test_symmetric_average_is_convolve1d(length: int, shape: tuple[int, ...], kernel: str,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    if kernel == "numpy":
        monkeypatch.setattr(native, "library", lambda: None)
    elif native.library() is None:
        pytest.skip("the C kernels are not built (pip install -e .)")
    h = hann_weights(length)
    if length // 2 >= shape[-1]:
        pytest.skip("the filter is longer than the spectrum: smooth() hands it to scipy")
    x = np.random.default_rng(length).random(shape).astype(np.float32) * 10
    want = convolve1d(x, h, axis=-1, mode="mirror")
    assert np.array_equal(symmetric_average(x, h), want)
    assert np.array_equal(smooth(x, h), want)


def test_short_spectra_fall_back_to_scipy() -> None:
    h = hann_weights(31)
    x = np.random.default_rng(1).random((2, 9)).astype(np.float32)
    assert np.array_equal(smooth(x, h), convolve1d(x, h, axis=-1, mode="mirror"))
