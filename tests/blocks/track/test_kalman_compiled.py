"""The two-model Kalman bank in C (blocks/track/_kalman.c) beside its numpy code.

Not the same bits (numpy's small matrix products go to BLAS, its logarithms and arc cosines are its own), so
each step is compared to a relative 1e-12 and a whole run's tracks to 1e-9 with the same ids in every slot;
the prediction's projections (only for a bank of one track, as numpy's reshape of einsum's output gives) are
compared too.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from flowears.blocks import native
from flowears.blocks.track import synthetic as sy
from flowears.blocks.track.groups import Handover, Lifecycle
from flowears.blocks.track.kalman import KalmanBank, make_kalman_tracker

pytestmark = pytest.mark.skipif(native.library() is None, reason="the C kernels are not built (pip install -e .)")


def _close(a: np.ndarray, b: np.ndarray, rel: float) -> None:
    assert a.shape == b.shape
    assert np.max(np.abs(a - b), initial=0.0) <= rel * max(np.max(np.abs(a), initial=0.0), 1e-300)


def _numpy(monkeypatch: pytest.MonkeyPatch, fn, *args):
    with monkeypatch.context() as m:
        m.setattr(native, "library", lambda: None)
        return fn(*args)


@pytest.mark.parametrize("tracks", [1, 2, 4])
def test_each_step_beside_numpy(tracks: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(tracks)
    bank = KalmanBank(512 / 48000, still=(0.5, 0.005), observation_std=np.radians(2.0))
    for d in sy.random_directions(tracks, rng):
        bank.spawn(d)
    for step in range(40):
        obs = np.concatenate([sy.random_directions(2, rng), bank.x[:1, :3] + rng.normal(0, 0.02, (1, 3))])
        obs /= np.linalg.norm(obs, axis=1, keepdims=True)
        p_pair = rng.random((tracks, 3)) * 0.3
        p_pair[:, 0] *= step % 3 != 0                 # some frames without that observation
        p_seen = p_pair.sum(axis=1)
        c, n = bank, copy.deepcopy(bank)
        c.predict()
        _numpy(monkeypatch, n.predict)
        for name in ("x", "P", "xm", "Pm", "mu"):
            _close(getattr(n, name), getattr(c, name), 1e-12)
        _close(_numpy(monkeypatch, n.log_likelihood, obs), c.log_likelihood(obs), 1e-12)
        c.update(obs, p_pair, p_seen)
        _numpy(monkeypatch, n.update, obs, p_pair, p_seen)
        for name in ("x", "P", "xm", "Pm", "mu"):
            _close(getattr(n, name), getattr(c, name), 1e-12)
        bank = n                                        # the next step from numpy's state: no drift between them


def test_a_run_gives_the_numpy_tracks(monkeypatch: pytest.MonkeyPatch) -> None:
    frames = 500
    a = sy.static(40.0, frames, 10.0, stop=250)
    b = sy.moving(-80.0, 20.0, frames, -5.0)
    b[:100] = np.nan
    c = sy.static(-150.0, frames, 30.0, start=300)
    pot = sy.potentials_stream(np.stack([a, b, c]), q=4, seed=3)

    def run() -> np.ndarray:
        core = make_kalman_tracker(lifecycle=Lifecycle(confirm_time=0.1, delete_time=0.35, delete_time_max=0.5,
                                                       new_min_separation=25, slots=12),
                                   handover=Handover(handover_separation=25), still=(0.5, 0.005))
        return np.stack([core.step(f) for f in pot])

    compiled, numpy_path = run(), _numpy(monkeypatch, run)
    np.testing.assert_array_equal(compiled[..., 0], numpy_path[..., 0])
    assert (compiled[..., 0] >= 0).any()
    np.testing.assert_allclose(compiled, numpy_path, rtol=0, atol=1e-9)
