"""The post-filter's recursion in C (blocks/sep/_postfilter.c) gives the numpy recursion's bits, at any batch."""

from __future__ import annotations

import numpy as np
import pytest

from flowears.blocks import native
from flowears.blocks.sep.postfilter import MultiSourcePostFilter, hann_weights, smooth

T, S, K = 50, 4, 513


def _inputs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    y = ((rng.standard_normal((T, S, K)) + 1j * rng.standard_normal((T, S, K))) * rng.random((T, 1, K)))
    y = y.astype(np.complex64)
    y[10:14, 0, :40] = 0                                  # silence: the floors
    ids = np.full((T, S), -1)
    ids[2:, 0] = 1
    ids[5:30, 2] = 2
    ids[20:, 3] = 3
    ids[35:, 2] = 4                                       # a new source in a slot used before
    noise = rng.random((T, K)).astype(np.float32) * 0.1
    return y, ids, noise


def _run(batch: int, **options) -> tuple[np.ndarray, np.ndarray]:
    y, ids, noise = _inputs()
    pf = MultiSourcePostFilter(S, K, 48000 / 512, mcra_window=0.08, **options)   # restarts every 8 frames
    parts = [pf._frames(y[t:t + batch], ids[t:t + batch], lambda i, t=t: noise[t + i]) for t in range(0, T, batch)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


@pytest.mark.parametrize("batch", [1, 3, 16, T])
@pytest.mark.parametrize("options", [{}, {"reverb_level": 1.0}, {"eta": 0.0, "alpha_p_min": 0.0}])
def test_compiled_recursion_same_bits(batch: int, options: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    if native.library() is None:
        pytest.skip("the C kernels are not built (pip install -e .)")
    z_c, g_c = _run(batch, **options)
    monkeypatch.setattr(native, "library", lambda: None)
    z_np, g_np = _run(1, **options)
    assert z_c.tobytes() == z_np.tobytes() and g_c.tobytes() == g_np.tobytes()
    assert np.abs(z_np).max() > 0


@pytest.mark.parametrize("shape", [(1, 513), (3, 2, 513), (4, 2), (2, 3)])
def test_three_tap_average_same_bits(shape: tuple[int, ...], monkeypatch: pytest.MonkeyPatch) -> None:
    if native.library() is None:
        pytest.skip("the C kernels are not built (pip install -e .)")
    x = np.random.default_rng(1).random(shape).astype(np.float32)
    h = hann_weights(3)
    compiled = smooth(x, h)
    monkeypatch.setattr(native, "library", lambda: None)
    assert compiled.tobytes() == smooth(x, h).tobytes()
