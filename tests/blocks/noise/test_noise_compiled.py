"""The one-frame kernels of the noise blocks (``blocks/noise/_noise.c``) give the numpy path's bits."""

from __future__ import annotations

import numpy as np
import pytest

from flowears.blocks import native
from flowears.blocks.noise.mcra import McraEstimator
from flowears.blocks.noise.snr_weight import SnrWeighting

pytestmark = pytest.mark.skipif(native.library() is None, reason="the C kernels are not built")

SHAPE = (4, 129)
FRAMES = 300


def _power() -> np.ndarray:
    rng = np.random.default_rng(3)
    p = (rng.exponential(1.0, (FRAMES,) + SHAPE) * np.linspace(0.1, 10, SHAPE[1])).astype(np.float32)
    p[60:110, :, 20:70] *= 50      # a talker
    p[150:160] = 0                 # digital silence
    p[200:205, 1] = 1e-30          # power in the subnormal range's neighbourhood
    return p


def _run(batches: list[int], posterior: str) -> tuple[np.ndarray, np.ndarray]:
    """Noise and weights of the frames fed in batches of these sizes (one frame: the kernels; more: numpy)."""
    power = _power()
    est = McraEstimator(SHAPE, window=37)        # a window restart every 37 frames, some inside the batches
    wgt = SnrWeighting(SHAPE, 0.15, posterior=posterior)
    noise, weights, at = [], [], 0
    for b in batches:
        n = est.process(power[at:at + b])
        noise.append(n)
        weights.append(wgt.process(power[at:at + b], n))
        at += b
    assert at == FRAMES
    return np.concatenate(noise), np.concatenate(weights)


@pytest.mark.parametrize("posterior", ["subtract", "paper"])
def test_one_frame_at_a_time_gives_the_batched_numpy_bits(posterior):
    ref_noise, ref_weights = _run([64] * 4 + [44], posterior)
    noise, weights = _run([1] * FRAMES, posterior)
    assert noise.tobytes() == ref_noise.tobytes()
    assert weights.tobytes() == ref_weights.tobytes()


def test_kernels_and_numpy_take_turns_on_one_state():
    # a live run's batches are one frame; a file run's many: a state handed from one path to the other
    ref_noise, ref_weights = _run([64] * 4 + [44], "subtract")
    noise, weights = _run([1, 5, 1, 1, 40, 1, 1, 3] + [1] * 100 + [64, 64] + [1] * 19, "subtract")
    assert noise.tobytes() == ref_noise.tobytes()
    assert weights.tobytes() == ref_weights.tobytes()
