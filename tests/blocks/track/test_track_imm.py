"""The Kalman bank's optional interacting multiple models (a motion and a still velocity model per track)."""

import math

import numpy as np
import pytest

from flowears.block import BlockError, StreamMeta
from flowears.blocks.track import synthetic as sy
from flowears.blocks.track.kalman import Kalman, KalmanBank, _log_density
from flowears.blocks.track.synthetic import angle_deg, direction
from flowears.testing import run_block

DT = 512 / 48000
STD = math.radians(2.0)


def _noisy(truth: np.ndarray, seed: int) -> np.ndarray:
    """``truth`` ``(T, 3)`` with isotropic Gaussian noise of 2 degrees, back on the sphere."""
    obs = truth + np.random.default_rng(seed).normal(0.0, STD, truth.shape)
    return obs / np.linalg.norm(obs, axis=1, keepdims=True)


def _follow(b: KalmanBank, obs: np.ndarray) -> np.ndarray:
    """Positions ``(T, 3)`` of one track fed one certain observation per frame."""
    b.spawn(obs[0])
    out = []
    for o in obs:
        b.predict()
        b.update(o[None], np.ones((1, 1)), np.ones(1))
        out.append(b.positions()[0].copy())
    return np.array(out)


def _bank(imm: bool) -> KalmanBank:
    return KalmanBank(DT, observation_std=STD, still=(0.5, 0.005) if imm else None, switch_rate=0.05)


def test_still_source_converges_much_tighter_with_the_still_model():
    truth = np.broadcast_to(direction(40.0, 10.0), (1500, 3))
    errors = []
    for imm in (False, True):
        err = angle_deg(_follow(_bank(imm), _noisy(truth, 1)), truth)[500:]      # after 5 s
        errors.append(np.sqrt(np.mean(err ** 2)))
    single, imm = errors
    assert imm < 0.5 * single, errors
    b = _bank(True)
    _follow(b, _noisy(truth, 2))
    assert b.mu[0, 1] > 0.9                                           # the still model took over


def test_moving_source_is_still_followed():
    t = np.arange(1500) * DT
    truth = direction(-60.0 + 20.0 * t, 5.0)                          # 20 deg/s along the azimuth
    obs = _noisy(truth, 3)
    single = angle_deg(_follow(_bank(False), obs), truth)[100:]
    b = _bank(True)
    err = angle_deg(_follow(b, obs), truth)[100:]
    assert np.median(err) < 1.3 * np.median(single) + 0.1, (np.median(err), np.median(single))
    assert np.percentile(err, 95) < 3.0
    assert b.mu[0, 0] > 0.5                                           # the motion model holds
    speed = math.degrees(b.speeds()[0])
    assert 15.0 < speed < 25.0


def test_imm_keeps_positions_on_the_sphere_and_models_per_track():
    b = _bank(True)
    for az in (0.0, 90.0, -120.0):
        b.spawn(direction(az, 80.0 if az == 90.0 else 0.0))
    obs = direction(np.array([2.0, 91.0]), np.array([0.0, 79.0]))
    p_pair = np.array([[0.9, 0.0], [0.0, 0.6], [0.05, 0.05]])
    for _ in range(30):
        b.predict()
        b.update(obs, p_pair, np.minimum(p_pair.sum(axis=1), 1.0))
    np.testing.assert_allclose(np.linalg.norm(b.positions(), axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nk,nk->n", b.x[:, :3], b.x[:, 3:]), 0.0, atol=1e-12)
    np.testing.assert_allclose(b.mu.sum(axis=1), 1.0, atol=1e-12)
    assert angle_deg(b.positions()[0], obs[0]) < 1.0
    b.remove(np.array([True, False, True]))
    assert b.xm.shape == (2, 2, 6) and b.Pm.shape == (2, 2, 6, 6) and b.mu.shape == (2, 2)
    b.predict()
    b.update(obs[:0], np.zeros((2, 0)), np.zeros(2))                 # no observation: probabilities predicted
    np.testing.assert_allclose(b.mu.sum(axis=1), 1.0, atol=1e-12)


def test_block_parameter_turns_it_on_and_batches_do_not_change_the_result():
    block = Kalman(still_motion=[0.5, 0.005], model_switch_rate=0.5)
    assert block.make_bank(DT, np.random.default_rng(0)).imm
    assert not Kalman().make_bank(DT, np.random.default_rng(0)).imm
    frames = 300
    a, b = sy.static(30.0, frames, 10.0), sy.moving(-60.0, 20.0, frames, -5.0)
    b[: frames // 3] = np.nan
    pot = sy.potentials_stream(np.stack([a, b]), q=4, seed=0)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024)
    one = run_block(Kalman(still_motion=[0.5, 0.005]), {"potentials": pot}, meta, batch=1)["tracks"]
    many = run_block(Kalman(still_motion=[0.5, 0.005]), {"potentials": pot}, meta, batch=64)["tracks"]
    np.testing.assert_array_equal(one, many)
    assert (one[:, :, 0] >= 0).sum(axis=1).max() >= 2                # both sources tracked
    default = run_block(Kalman(), {"potentials": pot}, meta)["tracks"]
    assert not np.array_equal(one, default)
    with pytest.raises(BlockError, match="still_motion"):
        run_block(Kalman(still_motion=[0.5, -1.0]), {"potentials": pot[:5]}, meta)


def test_a_source_that_starts_walking_after_standing_still_is_caught_up():
    t = np.arange(2000) * DT
    truth = direction(np.where(t < 10.0, 0.0, 20.0 * (t - 10.0)), 5.0)   # still 10 s, then 20 deg/s
    b = KalmanBank(DT, observation_std=STD, still=(0.5, 0.005), switch_rate=0.005)
    err = angle_deg(_follow(b, _noisy(truth, 4)), truth)
    start = int(10.0 / DT)
    assert err[start:].max() < 5.0                                    # measured 3.5 (one model: 2.5)
    assert np.median(err[-470:]) < 1.0                                # measured 0.65, as one model
    assert b.mu[0, 0] > 0.5


def test_a_deleted_imm_tracks_density_is_the_mixture_of_its_two_models():
    # revival: a quiet walker whose still model dominates is still likely where the moving model went
    bank = KalmanBank(512 / 48000, still=(0.5, 0.005))
    bank.spawn(direction(0.0))
    snap = bank.snapshot(0)
    snap["xm"][1, 0, :3] = direction(30.0)           # the moving model has walked 30 degrees on
    snap["Pm"][1, 0, :3, :3] = np.eye(3) * math.radians(8.0) ** 2
    snap["mu"][0] = (0.95, 0.05)
    obs = np.array([direction(0.0), direction(30.0), direction(-30.0)])
    got, peak = bank.log_density(snap, obs)
    spread = bank._spawn_eye                          # a first observation's scatter (spawn_spread)
    parts = [_log_density(snap["xm"][i, :, :3], snap["Pm"][i, :, :3, :3] + spread, obs)[0] + math.log(w)
             for i, w in enumerate(snap["mu"][0])]
    np.testing.assert_allclose(got, np.logaddexp(*parts))
    # where the moving model went, the density beats a new talker's 1 / (4 pi); on the other side it does not
    assert got[1] > -math.log(4 * math.pi) > got[2]
    assert peak >= got.max() - 1e-9
