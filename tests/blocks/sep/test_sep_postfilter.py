"""sep.PostFilter: its pieces (exp1 table, MCRA), what it does to noise and leakage, and batching."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.special
from sep_mixtures import direction, mixture, sir_db, tracks

from flowears.arrays import MicArray
from flowears.block import StreamMeta
from flowears.blocks.sep import Gss, PostFilter
from flowears.blocks.sep.gss import GeometricSourceSeparation
from flowears.blocks.sep.postfilter import _LSTAT, HalfExp1, MultiSourcePostFilter
from flowears.blocks.sep.steering import Steering
from flowears.testing import run_block

FRAME_RATE = 48000 / 512


def noise_frames(rng, frames, bins, level):
    return (level * (rng.standard_normal((frames, bins)) + 1j * rng.standard_normal((frames, bins)))
            / np.sqrt(2)).astype(np.complex64)


def test_half_exp1_table_is_accurate():
    h = HalfExp1()
    v = np.logspace(-12, np.log10(39.9), 100000).astype(np.float32)
    np.testing.assert_allclose(h(v), 0.5 * scipy.special.exp1(v.astype(np.float64)), atol=2e-5)
    assert np.all(h(np.array([40.0, 1e3, 1e30], np.float32)) < 1e-18)
    assert np.isfinite(h(np.array([0.0, 1e-30], np.float32))).all()


def test_mcra_follows_the_noise_up_and_down():
    """The per-source noise floor rises with the noise (ManyEars C's only fell) and falls back."""
    rng = np.random.default_rng(0)
    pf = MultiSourcePostFilter(1, 64, FRAME_RATE)
    levels = [(300, 1.0), (500, np.sqrt(10.0)), (300, 1.0)]       # power 1, 10 (+10 dB), 1
    ids = np.array([1])
    estimates = []
    for frames, lv in levels:
        y = noise_frames(rng, frames, 64, lv)
        for t in range(frames):
            pf.step(y[t:t + 1], ids)
            estimates.append(pf.state[_LSTAT, 0].mean())
    est = 10 * np.log10(np.array(estimates))
    assert abs(est[290]) < 2                                        # settled on the first level
    assert abs(est[300 + 490] - 10) < 2                             # followed the noise up (within 2 L frames)
    assert abs(est[800 + 150]) < 2                                  # and back down


def separated_with_components(mix, trk):
    """GSS outputs and, per source and for the noise, what of it reached each output."""
    st = Steering(mix["array"].positions, mix["meta"].sample_rate, mix["meta"].frame_length)
    gss = GeometricSourceSeparation(st, trk.shape[1])
    parts = list(mix["images"]) + [mix["noise"]]
    t_total = mix["x"].shape[0]
    y = np.zeros((t_total, gss.s, gss.k), np.complex64)
    comps = np.zeros((len(parts), t_total, gss.s, gss.k), np.complex64)
    for t in range(t_total):
        w = gss.w.copy()
        y[t] = gss.step(mix["x"][t], trk[t])
        comps[:, t] = [(w * p[t][None]).sum(axis=1) for p in parts]
    return y, comps


@pytest.mark.parametrize("eta, kept_min", [(0.3, 0.25), (0.0, 0.7)])
def test_postfilter_raises_sir_and_snr_on_stationary_noise(eta, kept_min):
    """Noise and leakage go down; the leakage term trades some target energy for SIR (these synthetic
    sources overlap in every bin, unlike speech), without it the target is nearly untouched."""
    mix = mixture(frames=400, noise=0.1, seed=11, on=0.5)
    u = mix["u"]
    trk = tracks(400, [(1, u[0]), (2, u[1])])
    y, comps = separated_with_components(mix, trk)
    gain = run_block(PostFilter(eta=eta), {"separated": y, "tracks": trk}, mix["meta"])["gain"]
    late = slice(200, None)
    for s, other in ((0, 1), (1, 0)):
        target, interf, noise = comps[s, late, s], comps[other, late, s], comps[2, late, s]
        g = gain[late, s]
        sir_sep, sir_post = sir_db(target, interf), sir_db(g * target, g * interf)
        snr_sep, snr_post = sir_db(target, noise), sir_db(g * target, g * noise)
        if eta:
            assert sir_post > sir_sep + 3, (s, sir_sep, sir_post)
        assert snr_post > snr_sep + 2, (s, snr_sep, snr_post)
        kept = np.sum(np.abs(g * target) ** 2) / np.sum(np.abs(target) ** 2)
        assert kept > kept_min, (s, kept)


def test_postfilter_keeps_a_clean_source():
    """One source, no noise: the gain stays near 1 where the source is."""
    mix = mixture(frames=300, directions=((20, 0),), levels=(1.0,), noise=1e-5, seed=12)
    trk = tracks(300, [(1, mix["u"][0]), None])
    sep = run_block(Gss(), {"spectra": mix["x"], "tracks": trk}, mix["meta"])["separated"]
    out = run_block(PostFilter(), {"separated": sep, "tracks": trk}, mix["meta"])
    z, gain = out["postfiltered"], out["gain"]
    late = slice(50, None)
    kept = np.sum(np.abs(z[late, 0]) ** 2) / np.sum(np.abs(sep[late, 0]) ** 2)
    assert kept > 0.85, kept                                        # less than 0.7 dB lost
    loud = np.abs(sep[late, 0]) ** 2 > 1e-3
    assert np.median(gain[late, 0][loud]) > 0.9
    assert np.all(z[:, 1] == 0) and np.all(gain[:, 1] == 0)         # empty slot


def test_a_new_source_is_not_muted_and_microphone_noise_helps_at_once():
    """A source that starts loud keeps its first frames; seeded with the microphones' noise, the
    post-filter also removes noise from the first frames on."""
    mix = mixture(frames=120, directions=((20, 0),), levels=(1.0,), noise=0.1, seed=13, on=0.5)
    mix["images"][0, :4] *= 3                                      # loud first frames
    x = mix["images"].sum(axis=0) + mix["noise"]
    trk = tracks(120, [(1, mix["u"][0])])
    st = Steering(mix["array"].positions, 48000, 1024)
    gss = GeometricSourceSeparation(st, 1)
    sep, target, noise = (np.zeros((120, 1, 513), np.complex64) for _ in range(3))
    for t in range(120):
        w = gss.w.copy()
        sep[t] = gss.step(x[t], trk[t])
        target[t], noise[t] = (w * mix["images"][0, t]).sum(axis=1), (w * mix["noise"][t]).sum(axis=1)
    mic_noise = np.full(x.shape, 0.1 ** 2, np.float32)
    plain = run_block(PostFilter(), {"separated": sep, "tracks": trk}, mix["meta"])["gain"]
    seeded = run_block(PostFilter(), {"separated": sep, "tracks": trk, "noise": mic_noise}, mix["meta"])["gain"]
    first = slice(0, 60)
    for g in (plain, seeded):
        assert np.sum(np.abs(g[first] * target[first]) ** 2) / np.sum(np.abs(target[first]) ** 2) > 0.6
    gain_plain = sir_db(plain[first] * target[first], plain[first] * noise[first]) - sir_db(target[first], noise[first])
    gain_seeded = sir_db(seeded[first] * target[first], seeded[first] * noise[first]) - sir_db(target[first],
                                                                                              noise[first])
    assert gain_seeded > gain_plain + 2, (gain_plain, gain_seeded)


def test_no_nan_on_silence_tiny_and_huge_inputs():
    rng = np.random.default_rng(14)
    k = 513
    y = np.concatenate([np.zeros((30, 2, k), np.complex64),
                        noise_frames(rng, 60, 2 * k, 1e-20).reshape(60, 2, k),
                        noise_frames(rng, 60, 2 * k, 1e6).reshape(60, 2, k),
                        np.zeros((30, 2, k), np.complex64)])
    trk = tracks(y.shape[0], [(1, direction(0)), (2, direction(90))])
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024)
    out = run_block(PostFilter(), {"separated": y, "tracks": trk}, meta)
    assert np.isfinite(out["postfiltered"]).all() and np.isfinite(out["gain"]).all()
    assert out["gain"].max() <= 1 and out["gain"].min() >= 0
    assert np.all(out["postfiltered"][:30] == 0)


@pytest.mark.parametrize("with_noise", [False, True])
def test_batch_invariance(with_noise):
    mix = mixture(frames=140, noise=0.2, seed=15)
    u = mix["u"]
    trk = tracks(140, [(1, u[0]), None, (3, u[1])])
    trk[60:, 1, 0], trk[60:, 1, 1:4] = 5, direction(120)
    trk[100:, 0, 0] = 9                                             # same slot, new source
    sep = run_block(Gss(), {"spectra": mix["x"], "tracks": trk}, mix["meta"])["separated"]
    inputs = {"separated": sep, "tracks": trk}
    if with_noise:
        inputs["noise"] = np.full(mix["x"].shape, 0.04, np.float32)
    one = run_block(PostFilter(), inputs, mix["meta"], batch=1)
    many = run_block(PostFilter(), inputs, mix["meta"], batch=64)
    for name in ("postfiltered", "gain"):
        assert np.array_equal(one[name], many[name])
    block = PostFilter()
    first = run_block(block, inputs, mix["meta"])
    block.reset()
    assert np.array_equal(first["gain"], block.process(**inputs)["gain"])


@pytest.mark.parametrize("reverb_level", [0.0, 1.0])
def test_batch_invariance_across_minimum_windows_and_with_reverberation(reverb_level):
    """Batches of any size give the same result as frame by frame, also where a slot's MCRA minimum
    window restarts inside a batch (every 1.6 s, 150 frames) and with the reverberation term, whose
    gain feeds the next frame."""
    mix = mixture(frames=330, noise=0.2, seed=17)
    u = mix["u"]
    trk = tracks(330, [(1, u[0]), None, (3, u[1])])
    trk[40:, 1, 0], trk[40:, 1, 1:4] = 5, direction(120)             # slots start at different frames
    sep = run_block(Gss(), {"spectra": mix["x"], "tracks": trk}, mix["meta"])["separated"]
    inputs = {"separated": sep, "tracks": trk}
    runs = [run_block(PostFilter(reverb_level=reverb_level), inputs, mix["meta"], batch=b) for b in (1, 7, 64)]
    for out in runs[1:]:
        for name in ("postfiltered", "gain"):
            assert np.array_equal(runs[0][name], out[name])
    step = MultiSourcePostFilter(3, 513, FRAME_RATE, reverb_level=reverb_level)   # the one-frame API
    ids = np.rint(trk[:, :, 0]).astype(np.int64)
    gains = np.array([step.step(sep[t], ids[t])[1] for t in range(330)])
    assert np.array_equal(gains, runs[0]["gain"])


def test_four_microphones_at_16_khz_with_512_point_frames():
    arr = MicArray.from_param([[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0], [-0.1, -0.1, 0.0], [0.1, -0.1, 0.05]])
    mix = mixture(arr, sample_rate=16000, n=512, frames=300, directions=((40, 0), (-70, 10)), noise=0.2, seed=16)
    u = mix["u"]
    trk = tracks(300, [(1, u[0]), (2, u[1])])
    y, comps = separated_with_components(mix, trk)
    out = run_block(PostFilter(), {"separated": y, "tracks": trk}, mix["meta"])
    assert out["postfiltered"].shape == (300, 2, 257) and np.isfinite(out["postfiltered"]).all()
    g = out["gain"][150:, 0]
    target, noise = comps[0, 150:, 0], comps[2, 150:, 0]
    assert sir_db(g * target, g * noise) > sir_db(target, noise) + 3
