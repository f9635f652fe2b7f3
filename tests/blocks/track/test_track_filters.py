"""The per-source filters: particle motion and weights (eqs 7-10, 28-34), Kalman prediction and PDA."""

import math

import numpy as np
import pytest

from flowears.blocks.track.kalman import KalmanBank
from flowears.blocks.track.particle_filter import ParticleBank, likelihood_kernel
from flowears.blocks.track.synthetic import angle_deg, direction

DT = 512 / 48000


def bank(**options):
    options.setdefault("rng", np.random.default_rng(0))
    return ParticleBank(500, DT, **options)


def test_likelihood_kernel_is_eq_31():
    d = np.array([0.0, 0.1, 1.0])
    want = 0.8 * np.exp(-80 * d) + 0.18 * np.exp(-8 * d)
    np.testing.assert_allclose(likelihood_kernel(d), want)
    np.testing.assert_allclose(likelihood_kernel(d, 0.02), want + 0.02 * np.exp(-0.4 * d))
    assert likelihood_kernel(np.array([0.0]), 0.02)[0] == pytest.approx(1.0)


def test_motion_constants_follow_eqs_9_and_10_with_the_stream_interval():
    b = bank()
    a = np.exp(-np.array([2.0, 0.05, 0.5]) * DT)
    np.testing.assert_allclose(b.motion[0], a)
    np.testing.assert_allclose(b.motion[1], np.array([0.04, 0.5, 0.2]) * np.sqrt(1 - a ** 2))
    slow = ParticleBank(10, 0.04, rng=np.random.default_rng(0))     # the paper's Delta T
    assert slow.motion[0, 0] == pytest.approx(math.exp(-2.0 * 0.04))


def test_prediction_keeps_particles_on_the_sphere_with_tangent_velocity():
    b = bank()
    b.spawn(direction(30.0, 20.0))
    b.spawn(direction(-100.0, -5.0))
    for _ in range(50):
        b.predict()
    pos, vel = b.X[0:3], b.X[3:6]
    np.testing.assert_allclose(np.einsum("knf,knf->nf", pos, pos), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("knf,knf->nf", pos, vel), 0.0, atol=1e-12)


def test_state_shares_follow_the_ratios():
    b = ParticleBank(20000, DT, ratios=(0.1, 0.4, 0.5), rng=np.random.default_rng(1))
    b.spawn(direction(0.0))
    for _ in range(20):
        b.predict()
    shares = np.bincount(b.state.ravel(), minlength=3) / 20000
    np.testing.assert_allclose(shares, [0.1, 0.4, 0.5], atol=0.02)


def test_states_keep_switching_after_a_track_is_removed():
    # A removal used to leave the particle array transposed in memory, and the state switches of every
    # later prediction went to a copy: each particle kept its motion state until the next spawn.
    b = ParticleBank(2000, DT, ratios=(0.1, 0.4, 0.5), rng=np.random.default_rng(3))
    for azimuth in (0.0, 90.0, -90.0):
        b.spawn(direction(azimuth))
    b.remove(np.array([True, False, True]))
    before = b.state.copy()
    for _ in range(60):  # about 0.6 s: most particles switch at least once at the default rate
        b.predict()
    assert (b.state != before).mean() > 0.2
    shares = np.bincount(b.state.ravel(), minlength=3) / b.state.size
    np.testing.assert_allclose(shares, [0.1, 0.4, 0.5], atol=0.05)


def test_velocity_spread_is_beta():
    # a constant-velocity-only filter: the velocity is stationary with standard deviation beta per axis
    b = ParticleBank(4000, DT, ratios=(0, 1, 0), rng=np.random.default_rng(2))
    b.spawn(direction(0.0, 0.0))
    for _ in range(100):
        b.predict()
    speed2 = np.einsum("knf,knf->nf", b.X[3:6], b.X[3:6])
    assert np.sqrt(speed2.mean() / 2) == pytest.approx(0.5, rel=0.1)   # tangent: two of three axes


def test_weights_ignore_frames_where_the_source_is_not_observed():
    b = bank()
    b.spawn(direction(10.0))
    b.predict()
    w = b.w.copy()
    obs = direction(np.array([10.0, 50.0]))
    b.log_likelihood(obs)
    b.update(obs, np.zeros((1, 2)), np.zeros(1))
    np.testing.assert_array_equal(b.w, w)


def test_weights_move_the_estimate_to_the_observation_and_resample():
    b = bank(spawn_spread=math.radians(10.0))
    b.spawn(direction(0.0))
    obs = direction(np.array([6.0]))                   # (1, 3)
    for _ in range(20):
        b.predict()
        b.log_likelihood(obs)
        b.update(obs, np.ones((1, 1)), np.ones(1))
    assert angle_deg(b.positions()[0], obs[0]) < 1.0
    n_eff = 1.0 / np.sum(b.w ** 2)
    assert n_eff >= 0.7 * b.F                    # resampled whenever it fell below 0.7 F (eq 34)


def test_systematic_resampling_copies_in_proportion_to_the_weights():
    b = ParticleBank(1000, DT, rng=np.random.default_rng(3))
    b.spawn(direction(0.0))
    b.X[0, 0, :] = np.arange(1000)                # tag each particle
    w = np.zeros(1000)
    w[[3, 500, 999]] = [0.5, 0.3, 0.2]
    b.w[0] = w
    b._resample()
    counts = np.bincount(b.X[0, 0, :].astype(int), minlength=1000)
    assert counts[3] == 500 and counts[500] == 300 and counts[999] == 200
    np.testing.assert_allclose(b.w, 1.0 / 1000)


def test_kalman_pda_with_certain_observation_is_the_kalman_update():
    k = KalmanBank(DT, observation_std=0.05)
    k.spawn(direction(0.0))
    k.predict()
    x, p = k.x.copy(), k.P.copy()
    obs = direction(np.array([3.0]))                   # (1, 3)
    k.update(obs, np.ones((1, 1)), np.ones(1))
    s = p[0, :3, :3] + 0.05 ** 2 * np.eye(3)
    gain = p[0][:, :3] @ np.linalg.inv(s)
    want = x[0] + gain @ (obs[0] - x[0, :3])
    want_pos = want[:3] / np.linalg.norm(want[:3])
    np.testing.assert_allclose(k.x[0, :3], want_pos, atol=1e-12)
    np.testing.assert_allclose(k.P[0], p[0] - gain @ s @ gain.T, atol=1e-12)


def test_kalman_likelihood_is_a_density_per_steradian():
    k = KalmanBank(DT, observation_std=math.radians(5.0), observation_mass=1.0)
    k.spawn(direction(0.0, 0.0))
    # integrate exp(loglik) over a fine grid of the sphere: close to 1
    az, el = np.meshgrid(np.linspace(-60, 60, 241), np.linspace(-60, 60, 241))
    obs = direction(az.ravel(), el.ravel())
    dens = np.exp(k.log_likelihood(obs)[0])
    cell = math.radians(0.5) ** 2 * np.cos(np.radians(el.ravel()))
    assert np.sum(dens * cell) == pytest.approx(1.0, abs=0.02)
    assert np.isfinite(k.log_likelihood(direction(np.array([180.0])))).all()   # antipode: tiny, finite
