"""sep.Gss and sep.DelayAndSum: geometry, separation quality, slot changes, robustness, batching."""

from __future__ import annotations

import numpy as np
import pytest
from sep_mixtures import direction, mixture, plane_wave, sir_db, tracks

from flowears.arrays import MicArray
from flowears.block import BlockError, ParamProblems, StreamMeta
from flowears.blocks.geometry import NearField, path_lengths
from flowears.blocks.sep import DelayAndSum, Gss, Mvdr
from flowears.blocks.sep.delay_and_sum import delay_and_sum
from flowears.blocks.sep.gss import GeometricSourceSeparation, adapt_per_bin
from flowears.blocks.sep.steering import Steering
from flowears.testing import run_block


def separate_with_components(sep, mix: dict, trk: np.ndarray):
    """Run a separator frame by frame and apply the unmixing rows used at each frame to each image.

    Returns the outputs (T, S, K) and the per-source components (n_sources, T, S, K) after the
    first frame (GSS is linear in X for a given W, so this measures leakage exactly).
    """
    x, images = mix["x"], mix["images"]
    t_total = x.shape[0]
    out = np.zeros((t_total, sep.s, sep.k), np.complex64)
    comps = np.zeros((images.shape[0], t_total, sep.s, sep.k), np.complex64)
    for t in range(t_total):
        w = sep.w.copy()
        out[t] = sep.step(x[t], trk[t])
        if t:
            comps[:, t] = [(w * images[i, t][None]).sum(axis=1) for i in range(images.shape[0])]
    return out, comps


def test_steering_vectors_match_the_array_delays_from_the_centroid():
    k = np.arange(513)
    for name in ("cube8", "manyears_robot8"):     # the robot array's centroid is 0.36 m below its origin
        arr = MicArray.from_param(name)
        st = Steering(arr.positions, 48000, 1024)
        u = np.array([direction(20, 30), direction(-135, -10)])
        a = st.vectors(u * 3.0)                                  # not normalised on purpose
        # MicArray.delays are from the origin; the steering's reference is the centroid c: u . c / 343 earlier
        lead = u @ arr.positions.mean(axis=0) * 48000 / 343.0
        want = np.array([plane_wave(arr, ui, 48000, 1024) * np.exp(-2j * np.pi * li * k / 1024)
                         for ui, li in zip(u, lead)])
        assert a.shape == (2, 8, 513) and a.dtype == np.complex64
        np.testing.assert_allclose(a, want, atol=5e-5)
        assert np.all(st.vectors(np.zeros((1, 3))) == 1)         # no direction: no delay
    # spherical waves from a point 1.5 m from the centroid c: path difference r - |c + r u - p_m|
    for name in ("cube8", "manyears_robot8"):
        arr = MicArray.from_param(name)
        u = direction(20, 30)
        near = Steering(arr.positions, 48000, 1024, near_field=NearField(source_distance=1.5)).vectors(u[None])[0]
        path = 1.5 - np.linalg.norm(arr.positions.mean(axis=0) + 1.5 * u - arr.positions, axis=1)
        want = np.exp(2j * np.pi * np.outer(path, k) * 48000 / (343.0 * 1024))
        np.testing.assert_allclose(near, want, atol=5e-5)
        np.testing.assert_allclose(near, np.exp(-2j * np.pi * np.outer(path_lengths(u, arr.positions, NearField(
            source_distance=1.5)), k) * 48000 / (343.0 * 1024)), atol=5e-5)


def test_separators_take_the_localizers_near_field_group_and_check_it_against_the_array():
    for block_type in (Gss, Mvdr, DelayAndSum):
        block = block_type(source_distance=1.6)
        assert block.near_field == NearField(source_distance=1.6)
        assert block_type().near_field.source_distance is None      # plane waves, as the localizers' default
        meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=MicArray.from_param("cube8"))
        with pytest.raises(ParamProblems) as exc:
            block_type(source_distance=0.2).derive(meta)              # inside the 0.28 m reach of the cube
        assert exc.value.problems[0][0] == "source_distance"


def test_vectorised_step_matches_the_per_bin_equations():
    arr = MicArray.from_param("cube8")
    st = Steering(arr.positions, 48000, 1024)
    gss = GeometricSourceSeparation(st, 2, mu=0.05, j1_weight=4.0, regularization=0.0625)
    rng = np.random.default_rng(3)
    a = st.vectors(np.array([direction(0), direction(100, 20)]))
    w = gss.initial_rows(a) + (0.02 * (rng.standard_normal((2, 8, 513)) + 1j * rng.standard_normal((2, 8, 513))))
    w = w.astype(np.complex64)
    x = (rng.standard_normal((8, 513)) + 1j * rng.standard_normal((8, 513))).astype(np.complex64)
    w_fast, w_ref = w.copy(), w.copy()
    y_fast = gss.adapt(w_fast, a, x)
    y_ref = adapt_per_bin(w_ref, a, x, 0.05, 4.0, 0.0625)
    np.testing.assert_allclose(y_fast, y_ref, atol=1e-5)
    np.testing.assert_allclose(w_fast, w_ref, atol=1e-6)
    assert np.abs(w_fast - w).max() > 1e-3                       # the step did something
    power = (rng.random(513) * 3).astype(np.float32)             # a running microphone power instead
    w_fast, w_ref = w.copy(), w.copy()
    gss.adapt(w_fast, a, x, power)
    adapt_per_bin(w_ref, a, x, 0.05, 4.0, 0.0625, power)
    np.testing.assert_allclose(w_fast, w_ref, atol=1e-6)


def test_initial_rows_are_the_geometric_fixed_point():
    """Without decorrelation, the pseudo-inverse start does not move: W A = (A^H A/M + l/2)^-1 A^H A/M."""
    arr = MicArray.from_param("cube8")
    st = Steering(arr.positions, 48000, 1024)
    gss = GeometricSourceSeparation(st, 2, mu=0.05, j1_weight=0.0, regularization=0.0625)
    a = st.vectors(np.array([direction(30, 10), direction(-60)]))
    w = gss.initial_rows(a)
    w0 = w.copy()
    x = np.ones((8, 513), np.complex64)
    gss.adapt(w, a, x)
    np.testing.assert_allclose(w, w0, atol=2e-6)
    wa = np.einsum("smk,rmk->ksr", w, a)                        # (K, S, S)
    gram = np.einsum("smk,rmk->ksr", a.conj(), a) / 8
    good = np.linalg.eigvalsh(gram)[:, 0] > 0.5                  # bins where the directions are distinct
    assert good.sum() > 300
    np.testing.assert_allclose(np.abs(np.diagonal(wa[good], axis1=1, axis2=2)), 1 / (1 + 0.0625 / 2), atol=0.06)
    assert np.abs(wa[good, 0, 1]).max() < 0.05                   # a null towards the other source


@pytest.mark.parametrize("init", ["pinv", "das"])
def test_gss_improves_sir_by_10_db_over_a_reference_microphone(init):
    mix = mixture(frames=300, noise=0.01, seed=1)
    u = mix["u"]
    trk = tracks(300, [(1, u[0]), (2, u[1])])
    st = Steering(mix["array"].positions, 48000, 1024)
    gss = GeometricSourceSeparation(st, 2, init=init)
    out, comps = separate_with_components(gss, mix, trk)
    late = slice(150, None)                                      # after convergence
    img = mix["images"]
    for s, other in ((0, 1), (1, 0)):
        sir_in = sir_db(img[s, late, 0], img[other, late, 0])     # reference microphone 0
        sir_out = sir_db(comps[s, late, s], comps[other, late, s])
        assert sir_out - sir_in >= 10, (init, s, sir_in, sir_out)
        # the target passes with about unit gain (geometric constraint); the instantaneous decorrelation
        # step lowers the output level a little (a bias of its fourth-order moments: docs/blocks/separation.md)
        gain_db = 10 * np.log10(np.sum(np.abs(comps[s, late, s]) ** 2)
                                / np.sum(np.abs(mix["sources"][s, late]) ** 2))
        assert -4 < gain_db < 0.5
    assert np.isfinite(out).all()


def test_gss_separates_better_than_delay_and_sum():
    mix = mixture(frames=300, seed=2)
    u = mix["u"]
    trk = tracks(300, [(1, u[0]), (2, u[1])])
    st = Steering(mix["array"].positions, 48000, 1024)
    _, comps = separate_with_components(GeometricSourceSeparation(st, 2), mix, trk)
    late = slice(150, None)
    sir_gss = sir_db(comps[0, late, 0], comps[1, late, 0])
    ds1 = np.array([delay_and_sum(mix["images"][1, t], st.vectors(u[:1]))[0] for t in range(300)])
    ds0 = np.array([delay_and_sum(mix["images"][0, t], st.vectors(u[:1]))[0] for t in range(300)])
    sir_das = sir_db(ds0[late], ds1[late])
    assert sir_gss > sir_das + 8, (sir_gss, sir_das)


def test_sources_appear_disappear_and_slots_are_reused():
    """Slot 1 is empty, then source 2 appears; later slot 0 gets a new id at a third direction."""
    t_total = 360
    mix = mixture(frames=t_total, directions=((30, 10), (-60, 0), (150, -20)), levels=(1, 1, 1), seed=4,
                  spans=((0, 240), (120, t_total), (240, t_total)))
    u = mix["u"]
    trk = np.zeros((t_total, 3, 5))
    trk[:, :, 0] = -1
    trk[:, 0, 0], trk[:, 0, 1:4] = 1, u[0]
    trk[120:, 1, 0], trk[120:, 1, 1:4] = 2, u[1]
    trk[240:, 0, 0], trk[240:, 0, 1:4] = 7, u[2]                # new id in slot 0: re-initialised
    st = Steering(mix["array"].positions, 48000, 1024)
    gss = GeometricSourceSeparation(st, 3)
    out, comps = separate_with_components(gss, mix, trk)
    assert np.all(out[:120, 1] == 0) and np.all(out[:, 2] == 0)  # empty slots give exact zeros
    # right after each change the slot follows its new source (the geometric start separates at once)
    for sl, slot, src in ((slice(121, 160), 1, 1), (slice(241, 280), 0, 2), (slice(60, 120), 0, 0)):
        target = comps[src, sl, slot]
        others = sum(comps[o, sl, slot] for o in range(3) if o != src)
        assert sir_db(target, others) > 12, (slot, src)
    assert np.isfinite(out).all()


def chirp_spectra(arr: MicArray, sample_rate: float, n: int, seconds: float, u: np.ndarray) -> np.ndarray:
    """STFT (contract conventions) of a full-band chirp arriving as a far-field plane wave."""
    from flowears.blocks.dsp.windows import analysis_window

    hop = n // 2
    t = np.arange(int(seconds * sample_rate)) / sample_rate
    f1 = sample_rate / 2
    sig = np.sin(2 * np.pi * (20 * t + (f1 - 20) * t ** 2 / (2 * seconds)))   # 20 Hz -> Nyquist
    frames = np.lib.stride_tricks.sliding_window_view(np.concatenate([np.zeros(n - hop), sig]), n)[::hop]
    s = np.fft.rfft(frames * analysis_window("power_complementary", n, hop), axis=-1)     # (T, K)
    return (s[:, None, :] * plane_wave(arr, u, sample_rate, n)[None]).astype(np.complex64)


@pytest.mark.parametrize("block_type", [Gss, Mvdr, DelayAndSum])
def test_no_nan_on_a_chirp_on_silence_and_on_extreme_levels(block_type):
    arr = MicArray.from_param("cube8")
    x = chirp_spectra(arr, 48000, 1024, 2.0, direction(45, 20))
    t_total = x.shape[0]
    inputs = np.concatenate([x, np.zeros_like(x[:40]), x[:40] * np.float32(1e-20), x[:40] * np.float32(1e4)])
    trk = tracks(inputs.shape[0], [(1, direction(45, 20)), (2, direction(-90, 0)), None])
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    out = run_block(block_type(), {"spectra": inputs, "tracks": trk}, meta)["separated"]
    assert out.shape == (inputs.shape[0], 3, 513) and out.dtype == np.complex64
    assert np.isfinite(out).all()
    assert np.all(out[:, :, -1].imag == 0) and np.all(out[:, :, 0].imag == 0)   # DC and Nyquist are real
    assert np.all(out[t_total:t_total + 40] == 0)                                   # silence in, silence out
    # the chirp reaches the Nyquist bin and comes out of the slot steered at it
    late = out[t_total - 8:t_total, 0, -40:]
    assert np.abs(late).max() > 0.1 * np.abs(x[t_total - 8:t_total, 0, -40:]).max()


@pytest.mark.parametrize("block_type", [Gss, Mvdr, DelayAndSum])
def test_batch_invariance(block_type):
    mix = mixture(frames=130, seed=5)
    u = mix["u"]
    trk = tracks(130, [(1, u[0]), None, (3, u[1])])
    trk[70:, 1, 0], trk[70:, 1, 1:4] = 4, direction(120, 0)
    inputs = {"spectra": mix["x"], "tracks": trk}
    one = run_block(block_type(), inputs, mix["meta"], batch=1)["separated"]
    many = run_block(block_type(), inputs, mix["meta"], batch=64)["separated"]
    assert np.array_equal(one, many)
    assert np.array_equal(one, run_block(block_type(), inputs, mix["meta"], batch=5)["separated"])
    block = block_type()
    again = run_block(block, inputs, mix["meta"])["separated"]
    block.reset()
    assert np.array_equal(again, block.process(**inputs)["separated"])   # reset returns to the start
    assert np.array_equal(one, again)


def test_four_microphones_at_16_khz_with_512_point_frames():
    arr = MicArray.from_param([[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0], [-0.1, -0.1, 0.0], [0.1, -0.1, 0.05]])
    mix = mixture(arr, sample_rate=16000, n=512, frames=400, directions=((40, 0), (-70, 10)), seed=6)
    u = mix["u"]
    trk = tracks(400, [(1, u[0]), (2, u[1])])
    out = run_block(Gss(), {"spectra": mix["x"], "tracks": trk}, mix["meta"])["separated"]
    assert out.shape == (400, 2, 257) and np.isfinite(out).all()
    st = Steering(arr.positions, 16000, 512)
    _, comps = separate_with_components(GeometricSourceSeparation(st, 2), mix, trk)
    late = slice(200, None)
    img = mix["images"]
    for s, other in ((0, 1), (1, 0)):
        gain = sir_db(comps[s, late, s], comps[other, late, s]) - sir_db(img[s, late, 0], img[other, late, 0])
        assert gain >= 10, (s, gain)


def test_missing_or_mismatched_array_is_a_clear_error():
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024)
    with pytest.raises(BlockError, match="no microphone array"):
        Gss().derive(meta)
    mix = mixture("manyears_robot8", frames=4)
    meta4 = StreamMeta(sample_rate=48000, hop=512, frame_length=1024,
                       array=MicArray.from_param([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]))
    with pytest.raises(BlockError, match="4 microphones"):
        run_block(Gss(), {"spectra": mix["x"], "tracks": tracks(4, [(1, mix["u"][0])])}, meta4)


def test_crossing_sources_stay_finite_and_bounded():
    """Two tracks passing through the same direction make A singular for a while: no blow-up."""
    t_total = 200
    mix = mixture(frames=t_total, directions=((30, 0), (-30, 0)), seed=7)
    trk = tracks(t_total, [(1, direction(30)), (2, direction(-30))])
    az = np.concatenate([np.linspace(30, -30, t_total // 2), np.full(t_total - t_total // 2, -30.0)])
    trk[:, 0, 1:4] = [direction(a) for a in az]                  # slot 0 sweeps onto slot 1's direction
    for block in (Gss(), Gss(regularization=0.0), Mvdr(), DelayAndSum()):
        out = run_block(block, {"spectra": mix["x"], "tracks": trk}, mix["meta"])["separated"]
        assert np.isfinite(out).all()
        # never louder than the microphones by more than the regularised white-noise gain allows
        assert np.abs(out).max() < 5 * np.abs(mix["x"]).max()
