"""sep.Mvdr: distortionless response, nulls, the noise model, separation, slot changes, batching."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from sep_mixtures import direction, mixture, plane_wave, sir_db, tracks

from flowears.arrays import MicArray
from flowears.blocks.geometry import NearField
from flowears.blocks.sep import Mvdr
from flowears.blocks.sep.delay_and_sum import delay_and_sum
from flowears.blocks.sep.gss import GeometricSourceSeparation
from flowears.blocks.sep.mvdr import Lcmv, solve_small
from flowears.blocks.sep.steering import Steering
from flowears.testing import run_block


def with_activity(trk: np.ndarray, sources: np.ndarray, slots: tuple[int, ...]) -> np.ndarray:
    """The tracks with each slot's activity from its source's on/off envelope (1 or the tracker's 0.08)."""
    out = trk.copy()
    for slot, src in enumerate(slots):
        if src is not None:
            out[:, slot, 4] = np.where(np.abs(sources[src]).sum(axis=1) > 0, 1.0, 0.08)
    return out


def responses(sep: Lcmv, probes: np.ndarray, trk: np.ndarray) -> np.ndarray:
    """What ``sep``'s current weights give for each probe spectrum ``(P, M, K)``: ``(P, S, K)``.

    The output of a frame uses the weights learnt before it, so a copy of the state fed the probe
    gives exactly ``w^H probe``; the state itself does not move.
    """
    return np.array([copy.deepcopy(sep).process(p[None].astype(np.complex64), trk[None])[0] for p in probes])


def components(sep: Lcmv, mix: dict, trk: np.ndarray) -> np.ndarray:
    """Run ``sep`` on the mixture and apply each frame's weights to each source's image: ``(n, T, S, K)``."""
    img = mix["images"]
    out = np.zeros((img.shape[0], img.shape[1], sep.s, sep.k), np.complex64)
    for t in range(img.shape[1]):
        out[:, t] = responses(sep, img[:, t], trk[t])
        sep.process(mix["x"][t][None], trk[t][None])
    return out


def test_solve_small_matches_lapack():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 5):
        z = rng.standard_normal((4, 7, n, n)) + 1j * rng.standard_normal((4, 7, n, n))
        g = z @ np.conj(np.swapaxes(z, -1, -2)) + 0.1 * np.eye(n)
        b = rng.standard_normal((4, 7, n)) + 1j * rng.standard_normal((4, 7, n))
        want = np.linalg.solve(g, b[..., None])[..., 0]
        np.testing.assert_allclose(solve_small(g.copy(), b.copy()), want, rtol=1e-8, atol=1e-10)


def test_distortionless_towards_the_source_nulls_towards_the_others_and_learns_an_untracked_one():
    """Two tracked plane waves and an untracked interferer 10 dB above them: after adaptation each output
    keeps its source, nulls the other tracked one (constraint) and attenuates the untracked one (noise model)."""
    mix = mixture(frames=300, directions=((30, 10), (-60, 0), (150, -20)), levels=(1, 1, 3), noise=0.01,
                  mismatch=False, seed=3, on=0.6)
    u = mix["u"]
    trk = with_activity(tracks(300, [(1, u[0]), (2, u[1])]), mix["sources"], (0, 1))
    arr = mix["array"]
    st = Steering(arr.positions, 48000, 1024)
    sep = Lcmv(st, 2)
    sep.process(mix["x"], trk)
    probes = np.array([plane_wave(arr, ui, 48000, 1024) for ui in u])      # unit plane waves, (3, M, K)
    r = responses(sep, probes, trk[-1])                                      # (probe, slot, K)
    a = st.vectors(u[:2])
    gram = np.einsum("smk,rmk->ksr", a.conj(), a) / 8
    band = np.linalg.eigvalsh(gram)[:, 0] > 0.5                 # bins where the two directions are distinct
    assert band.sum() > 400
    np.testing.assert_allclose(r[0, 0, band], 1, atol=5e-3)                 # distortionless
    np.testing.assert_allclose(r[1, 1, band], 1, atol=5e-3)
    assert np.abs(r[1, 0, band]).max() < 5e-3 and np.abs(r[0, 1, band]).max() < 5e-3   # nulls
    # the untracked interferer: power response, against delay-and-sum's and the geometric start's
    das = delay_and_sum(probes[2], st.vectors(u[:2]))                        # (2, K)
    start = responses(Lcmv(st, 2), probes, trk[0])[2]                        # a fresh slot: pseudo-inverse
    for slot in (0, 1):
        learnt = np.mean(np.abs(r[2, slot, band]) ** 2)
        # learnt in the sources' pauses: 17.5 dB under delay-and-sum (bound 10 dB), and under the geometric start
        assert learnt < 0.1 * np.mean(np.abs(das[slot, band]) ** 2), slot
        assert learnt < 0.1 * np.mean(np.abs(start[slot, band]) ** 2), slot


def test_distortionless_towards_a_point_source_with_the_near_field_model():
    arr = MicArray.from_param("manyears_robot8")                 # its centroid is 0.36 m below its origin
    c = arr.positions.mean(axis=0)
    u = np.array([direction(20, 10), direction(-100, 0)])
    k = np.arange(513)
    # spherical waves from 1.6 m from the centroid, phase referred to the centroid
    path = np.linalg.norm(c + 1.6 * u[:, None, :] - arr.positions, axis=-1) - 1.6           # (2, M)
    probes = np.exp(-2j * np.pi * path[:, :, None] * k * 48000 / (343.0 * 1024))
    sep = Lcmv(Steering(arr.positions, 48000, 1024, near_field=NearField(source_distance=1.6)), 3)
    trk = tracks(1, [(1, u[0]), None, (2, u[1])])[0]
    sep.process(np.zeros((1, 8, 513), np.complex64) + probes[0] * 0.1, trk[None])   # a first frame
    r = responses(sep, probes, trk)
    gram = np.einsum("smk,rmk->ksr", probes.conj(), probes) / 8
    band = np.linalg.eigvalsh(gram)[:, 0] > 0.5                 # bins where the two directions are distinct
    assert band.sum() > 400
    np.testing.assert_allclose(r[0, 0, band], 1, atol=5e-3)
    np.testing.assert_allclose(r[1, 2, band], 1, atol=5e-3)
    assert np.abs(r[1, 0, band]).max() < 2e-3 and np.abs(r[0, 2, band]).max() < 2e-3
    assert np.all(r[:, 1] == 0)                                  # the empty slot


def test_mvdr_improves_sir_more_than_gss_on_a_short_mixture():
    mix = mixture(frames=160, noise=0.01, seed=1)
    u = mix["u"]
    trk = with_activity(tracks(160, [(1, u[0]), (2, u[1])]), mix["sources"], (0, 1))
    st = Steering(mix["array"].positions, 48000, 1024)
    comps = components(Lcmv(st, 2), mix, trk)
    late, img = slice(80, None), mix["images"]
    gss = GeometricSourceSeparation(st, 2)
    gss_out = np.zeros_like(comps)
    for t in range(160):       # GSS is linear in X for its W of the frame: apply it to each image
        gss_out[:, t] = np.sum(gss.w[None] * img[:, t, None], axis=2)
        gss.step(mix["x"][t], trk[t])
    for s, other in ((0, 1), (1, 0)):
        sir_in = sir_db(img[s, late, 0], img[other, late, 0])                # reference microphone 0
        gain = sir_db(comps[s, late, s], comps[other, late, s]) - sir_in
        assert gain >= 15, (s, gain)
        assert gain > sir_db(gss_out[s, late, s], gss_out[other, late, s]) - sir_in + 2
        level = 10 * np.log10(np.sum(np.abs(comps[s, late, s]) ** 2) / np.sum(np.abs(mix["sources"][s, late]) ** 2))
        assert -1.5 < level < 0.5, level          # about unit gain (the geometry has +-1 dB mismatch)


def test_new_sources_are_separated_at_once_and_slots_are_reused():
    t_total = 200
    mix = mixture(frames=t_total, directions=((30, 10), (-60, 0), (150, -20)), levels=(1, 1, 1), seed=4,
                  spans=((0, 130), (60, t_total), (130, t_total)))
    u = mix["u"]
    trk = np.zeros((t_total, 3, 5))
    trk[:, :, 0] = -1
    trk[:, 0, 0], trk[:, 0, 1:4] = 1, u[0]
    trk[60:, 1, 0], trk[60:, 1, 1:4] = 2, u[1]
    trk[130:, 0, 0], trk[130:, 0, 1:4] = 7, u[2]                 # a new id in slot 0: starts again
    trk[:, :, 4] = 0.08
    on = np.abs(mix["sources"]).sum(axis=2) > 0                   # (3, T)
    trk[:130, 0, 4] = np.where(on[0, :130], 1, 0.08)
    trk[60:, 1, 4] = np.where(on[1, 60:], 1, 0.08)
    trk[130:, 0, 4] = np.where(on[2, 130:], 1, 0.08)
    sep = Lcmv(Steering(mix["array"].positions, 48000, 1024), 3)
    comps = components(sep, mix, trk)
    out = run_block(Mvdr(), {"spectra": mix["x"], "tracks": trk}, mix["meta"])["separated"]
    assert np.all(out[:60, 1] == 0) and np.all(out[:, 2] == 0)   # empty slots give exact zeros
    for sl, slot, src in ((slice(61, 80), 1, 1), (slice(131, 150), 0, 2), (slice(30, 60), 0, 0)):
        target = comps[src, sl, slot]
        others = sum(comps[o, sl, slot] for o in range(3) if o != src)
        assert sir_db(target, others) > 12, (slot, src)
    assert np.isfinite(out).all()


def test_batch_invariance_and_reset():
    mix = mixture(frames=100, seed=5)
    u = mix["u"]
    trk = tracks(100, [(1, u[0]), None, (3, u[1])])
    trk[50:, 1, 0], trk[50:, 1, 1:4] = 4, direction(120, 0)
    trk[:, 0, 1:4] = [direction(30 + 0.2 * t, 10) for t in range(100)]       # a moving track
    trk[:, :, 4] = np.random.default_rng(0).random((100, 3))
    inputs = {"spectra": mix["x"], "tracks": trk}
    one = run_block(Mvdr(), inputs, mix["meta"], batch=1)["separated"]
    assert np.array_equal(one, run_block(Mvdr(), inputs, mix["meta"], batch=64)["separated"])
    assert np.array_equal(one, run_block(Mvdr(), inputs, mix["meta"], batch=7)["separated"])
    block = Mvdr(source_distance=1.6)
    again = run_block(block, inputs, mix["meta"])["separated"]
    block.reset()
    assert np.array_equal(again, block.process(**inputs)["separated"])       # reset returns to the start
    assert not np.array_equal(again, one)                                    # the near-field group is used


@pytest.mark.parametrize("loading", [0.0, 0.1, 1000.0])
def test_silence_extreme_levels_and_crossing_tracks_stay_finite(loading):
    t_total = 120
    mix = mixture(frames=t_total, directions=((30, 0), (-30, 0)), seed=7)
    x = np.concatenate([mix["x"], np.zeros_like(mix["x"][:20]), mix["x"][:20] * np.float32(1e-20),
                        mix["x"][:20] * np.float32(1e4)])
    trk = tracks(x.shape[0], [(1, direction(30)), (2, direction(-30))])
    az = np.linspace(30, -30, x.shape[0])
    trk[:, 0, 1:4] = [direction(a) for a in az]                  # slot 0 sweeps onto slot 1's direction
    out = run_block(Mvdr(loading=loading), {"spectra": x, "tracks": trk}, mix["meta"])["separated"]
    assert np.isfinite(out).all()
    assert np.all(out[t_total:t_total + 20] == 0)                # silence in, silence out
    assert np.all(out[:, :, 0].imag == 0) and np.all(out[:, :, -1].imag == 0)
    assert np.abs(out[:t_total]).max() < 10 * np.abs(mix["x"]).max()
