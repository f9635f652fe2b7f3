"""MCRA: the noise floor follows the noise up and down, speech does not leak into it."""

import numpy as np

from flowears.block import StreamMeta
from flowears.blocks.noise import Mcra
from flowears.blocks.noise.mcra import McraEstimator
from flowears.testing import run_block


def noise_spectra(levels, m=2, k=33, seed=0):
    """Complex white-noise spectra whose power per bin is ``levels[t]`` in frame t."""
    rng = np.random.default_rng(seed)
    g = np.sqrt(np.asarray(levels, float) / 2)[:, None, None]
    return (g * (rng.standard_normal((len(levels), m, k)) + 1j * rng.standard_normal((len(levels), m, k))))


def db(x):
    return 10 * np.log10(x)


def test_floor_follows_a_10_db_step_up_and_back_down():
    window = 150
    levels = np.ones(1400)
    levels[400:1000] = 10.0
    x = noise_spectra(levels)
    est = McraEstimator(x.shape[1:], window=window)
    noise = est.process(np.abs(x) ** 2).mean(axis=(1, 2))
    assert abs(db(noise[380])) < 1.0
    # up: the minimum forgets the old floor within two windows, then the estimate converges
    assert abs(db(noise[400 + 2 * window + 100]) - 10) < 1.0
    assert abs(db(noise[999]) - 10) < 1.0
    # down: at once (the minimum falls with the power), then alpha_d's time constant
    assert abs(db(noise[1000 + 100])) < 1.0
    assert abs(db(noise[1399])) < 1.0


def test_speech_presence_still_detected_long_after_the_first_window():
    window = 50
    levels = np.ones(500)
    x = noise_spectra(levels, k=65, seed=1)
    # a loud "speech" burst in bins 20-40, 20 dB above the noise, eight windows after the start
    x[400:440, :, 20:40] *= 10.0
    power = np.abs(x) ** 2
    est = McraEstimator(x.shape[1:], window=window)
    est.process(power[:420])
    assert est.p[:, 20:40].min() > 0.9           # speech present in the burst's bins
    assert est.p[:, :20].mean() < 0.2            # and not in the others
    noise = np.concatenate([est.process(power[420:440]), est.process(power[440:])])
    before = McraEstimator(x.shape[1:], window=window).process(power[:400])[-1][:, 20:40].mean()
    rise = db(noise[19, :, 20:40].mean() / before)
    # recursive averaging without the speech test would follow the burst up by ~19 dB
    assert rise < 10.0
    assert abs(db(noise[-1].mean())) < 1.0      # back on the noise floor after the burst


def test_block_window_is_a_time_and_batches_do_not_matter():
    x = noise_spectra(np.ones(120), m=3, k=17).astype(np.complex64)
    assert Mcra().frames_per_window(StreamMeta(sample_rate=48000, hop=512)) == 150
    assert Mcra().frames_per_window(StreamMeta(sample_rate=16000, hop=128)) == 200
    assert Mcra(window_frames=20).frames_per_window(StreamMeta(sample_rate=16000, hop=128)) == 20
    meta = StreamMeta(sample_rate=16000, hop=256, frame_length=512)
    blk = Mcra(window=0.3)            # 19 frames: several window restarts inside the batches
    whole = run_block(blk, {"spectra": x}, meta)["noise"]
    assert whole.shape == (120, 3, 17) and whole.dtype == np.float32
    for batch in (1, 7, 19):
        np.testing.assert_array_equal(run_block(Mcra(window=0.3), {"spectra": x}, meta, batch=batch)["noise"],
                                      whole)
    assert np.all(whole > 0)


def test_estimate_starts_as_the_average_of_the_first_frames():
    # one periodogram is off by more than 3 dB in half the bins; the running mean of the first frames
    # (the update never slower than 1/(n+1)) settles within ten frames instead of alpha_d's twenty
    x = noise_spectra(np.ones(40), m=4, k=257, seed=5)
    power = np.abs(x) ** 2
    noise = McraEstimator(x.shape[1:]).process(power)
    np.testing.assert_allclose(noise[0], power[0], rtol=1e-6)
    np.testing.assert_allclose(noise[3], power[:4].mean(axis=0), rtol=1e-5)
    err = np.abs(db(noise[10]))
    assert np.mean(err < 3.0) > 0.95 and np.median(err) < 1.2


def test_presence_floor_in_blocks_is_the_floor_after_every_frame():
    """The speech-presence smoothing zeroes values below its floor a block of frames at a time: the
    numbers must be those of the floor after every frame, for any alpha_p (near 1 it falls back)."""
    from flowears.blocks.noise.mcra import _smooth_presence

    rng = np.random.default_rng(4)
    # long runs of 0 (p decays through the floor) broken by single 1s
    present = (rng.random((300, 2, 40)) < 0.03).astype(np.float32)
    present[:5, 0] = 1.0
    present[0, 1], present[1, 1] = 0.0, 1.0    # row 1 starts at the floor: below it, then a 1
    start = np.zeros((2, 40), np.float32)
    start[1] = 1e-12               # at the floor: from alpha_p 1 - 1e-6, one frame later it is below it
    for alpha in (0.0, 0.2, 0.5, 0.9, 0.99, 1 - 1e-6):
        a, f = np.float32(alpha), np.float32(1e-12)
        want = np.empty_like(present)
        prev = start.copy()
        for i in range(present.shape[0]):            # the floor after every frame, written out
            prev = a * prev + (1 - a) * present[i]
            prev[prev < f] = 0
            want[i] = prev
        got = _smooth_presence(present, alpha, start.copy(), 1e-12, out=np.empty_like(present))
        np.testing.assert_array_equal(got, want, err_msg=f"alpha_p {alpha}")
        if alpha == 0.2:
            assert np.count_nonzero((want > 0) & (want < 1e-6)) > 0 and np.count_nonzero(want == 0) > 1000
