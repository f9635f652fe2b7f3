"""SRP-PHAT: accuracy off the grid, successive sources, energy scale, batch invariance."""

import numpy as np
import pytest
from loc_planewave import TETRA4, C, angle_deg, plane_wave, random_directions, sensor_noise

from flowears.arrays import MicArray
from flowears.block import BlockError, StreamMeta
from flowears.blocks.geometry import NearField
from flowears.blocks.loc import SrpPhat
from flowears.blocks.loc import grid as sp_grid
from flowears.blocks.loc import srp_phat as sp
from flowears.blocks.loc.groups import Band, Detection
from flowears.testing import run_block

ARRAYS = [("cube8", 48000, 1024), ("manyears_robot8", 48000, 1024), ("tetra4", 16000, 512)]


def positions(name):
    return np.array(TETRA4) if name == "tetra4" else MicArray.from_param(name).positions


@pytest.mark.parametrize("name,fs,n", ARRAYS)
def test_one_plane_wave_is_found_off_the_grid(name, fs, n):
    rng = np.random.default_rng(7)
    pos = positions(name)
    tables = sp.make_tables(pos, fs, n)
    u = random_directions(16, rng)
    x = np.concatenate([plane_wave(pos, v, fs, n, 1, rng) for v in u]).astype(np.complex64)
    out = sp.srp_phat(x, None, tables, detection=Detection(count=1))
    err = angle_deg(out[:, 0, :3], u)
    # the grid is 4.3 deg apart: nearest-point answers would be off by up to ~2.5 deg, 1.2 deg on average
    assert err.max() < 0.3, err
    assert err.mean() < 0.1
    np.testing.assert_allclose(out[:, 0, 3], 1.0, atol=5e-3)     # a noise-free wave is fully coherent
    noisy = x + sensor_noise(x.shape, 20, rng).astype(np.complex64)
    err = angle_deg(sp.srp_phat(noisy, None, tables, detection=Detection(count=1))[:, 0, :3], u)
    assert err.max() < 1.0, err


def test_hierarchical_search_finds_the_exhaustive_grid_maximum():
    rng = np.random.default_rng(2)
    pos = positions("manyears_robot8")
    tables = sp.make_tables(pos, 48000, 1024)
    u = random_directions(24, rng)
    x = np.concatenate([plane_wave(pos, v, 48000, 1024, 1, rng) for v in u])
    x = (x + sensor_noise(x.shape, 0, rng)).astype(np.complex64)
    r = sp.cross_correlations(sp.weighted_phat(x, None, tables.bins), tables)
    fast, e_fast = sp.search(r, tables, refine=False)
    full, e_full = sp.search(r, tables, exhaustive=True, refine=False)
    np.testing.assert_array_equal(fast, full)
    np.testing.assert_array_equal(e_fast, e_full)


def test_two_sources_come_out_as_q0_and_q1():
    rng = np.random.default_rng(5)
    pos = positions("cube8")
    tables = sp.make_tables(pos, 48000, 1024)
    a = np.array([0.8, 0.5, 0.3])
    b = np.array([-0.6, 0.7, -0.2])
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    x = plane_wave(pos, a, 48000, 1024, 24, rng) + 0.7 * plane_wave(pos, b, 48000, 1024, 24, rng)
    x = (x + sensor_noise(x.shape, 20, rng)).astype(np.complex64)
    smooth = sp.CrossSpectrumSmoother(28, tables.bins.size, 0.7)
    for removal, smoother in (("projection", None), ("clean", smooth)):
        out = sp.srp_phat(x, None, tables, detection=Detection(count=4), smoother=smoother, removal=removal)[8:]
        assert np.all(angle_deg(out[:, 0, :3], a) < 2.0)
        assert np.all(angle_deg(out[:, 1, :3], b) < 2.0)
        assert np.all(out[:, 0, 3] > out[:, 1, 3])
        # nothing left after both are removed (CLEAN leaves the two waves' cross terms, which average out)
        assert np.all(out[:, 1, 3] > 2 * out[:, 2, 3]), (removal, out[:, 1:3, 3])
        np.testing.assert_allclose(out[:, 1:, 4], np.broadcast_to([0.3, 0.16, 0.03], (16, 3)))


def _alternating(pos, a, b, frames, rng):
    """Frames in which two white sources take turns bin by bin (each bin belongs to one of them)."""
    xa = plane_wave(pos, a, 48000, 1024, frames, rng)
    xb = plane_wave(pos, b, 48000, 1024, frames, rng)
    own = rng.random((frames, 1, xa.shape[2])) < 0.5
    return (np.where(own, xa, 0.2 * xa) + np.where(own, 0.2 * xb, xb) + sensor_noise(xa.shape, 20, rng)
            ).astype(np.complex64)


def test_clean_keeps_a_second_source_that_shares_pair_delays_with_the_first():
    # on the cube, talkers at +-45 degrees azimuth have the same delay on every pair along x and z, and
    # parallel steering vectors at every multiple of 758 Hz: projecting one out takes most of the other
    rng = np.random.default_rng(21)
    pos = positions("cube8")
    tables = sp.make_tables(pos, 48000, 1024)
    a, b = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0]), np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0])
    x = _alternating(pos, a, b, 30, rng)
    single = sp.srp_phat(x, None, tables, detection=Detection(count=2))[:, 0, 3]
    clean = sp.srp_phat(x, None, tables, detection=Detection(count=2), removal="clean")
    proj = sp.srp_phat(x, None, tables, detection=Detection(count=2), removal="projection")
    second = [np.minimum(angle_deg(o[:, 1, :3], a), angle_deg(o[:, 1, :3], b)) for o in (clean, proj)]
    assert np.mean(second[0] < 3.0) > 0.9                     # CLEAN: the other talker, nearly always
    kept_clean = np.median(clean[:, 1, 3] / single)
    kept_proj = np.median(proj[:, 1, 3] / single)
    assert kept_clean > 0.45 and kept_proj < 0.6 * kept_clean, (kept_clean, kept_proj)   # 0.54 and 0.21


def _direction(az_deg: float, el_deg: float) -> np.ndarray:
    az, el = np.radians(az_deg), np.radians(el_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def test_reestimation_removes_most_of_the_pull_of_a_simultaneous_talker():
    # the hard scene's talkers: their delays differ by 81 us only on the cube's vertical pairs, so each
    # search's peak leans towards the other talker's lobe; re-estimating each with the other removed
    # halves the error (0.60 -> 0.32 and 0.60 -> 0.31 degrees) and keeps the energies
    rng = np.random.default_rng(0)
    pos = positions("cube8")
    tables = sp.make_tables(pos, 48000, 1024)
    a, b = _direction(30, 5), _direction(-60, 0)
    xa = plane_wave(pos, a, 48000, 1024, 40, rng)
    xb = plane_wave(pos, b, 48000, 1024, 40, rng)
    own = rng.random((40, 1, xa.shape[2])) < 0.5
    x = (np.where(own, xa, 0.3 * xa) + np.where(own, 0.3 * xb, xb) + sensor_noise(xa.shape, 20, rng)
         ).astype(np.complex64)
    outs = [sp.srp_phat(x, None, tables, detection=Detection(count=4), reestimate=passes) for passes in (0, 1)]
    errors = [[np.median(np.minimum(angle_deg(o[:, 0, :3], v), angle_deg(o[:, 1, :3], v))) for v in (a, b)]
              for o in outs]
    np.testing.assert_array_equal(outs[1][:, :, 3:], outs[0][:, :, 3:])
    before, after = np.array(errors)
    assert np.all(before > 0.45) and np.all(after < 0.6 * before), errors


def test_reestimation_is_batch_invariant():
    rng = np.random.default_rng(4)
    arr = MicArray.from_param("cube8")
    x = (plane_wave(arr.positions, _direction(30, 5), 48000, 1024, 20, rng)
         + plane_wave(arr.positions, _direction(-60, 0), 48000, 1024, 20, rng))
    x = (x + sensor_noise(x.shape, 5, rng)).astype(np.complex64)
    w = rng.uniform(0, 1, x.shape).astype(np.float32)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    block = dict(count=3, reestimate=1)
    whole = run_block(SrpPhat(**block), {"spectra": x, "weights": w}, meta)["potentials"]
    plain = run_block(SrpPhat(count=3), {"spectra": x, "weights": w}, meta)["potentials"]
    assert not np.array_equal(whole[:, :2, :3], plain[:, :2, :3])
    np.testing.assert_array_equal(whole[:, 2], plain[:, 2])       # the third potential is not re-estimated
    for batch in (1, 7):
        part = run_block(SrpPhat(**block), {"spectra": x, "weights": w}, meta, batch=batch)["potentials"]
        np.testing.assert_array_equal(part, whole)


def test_clean_removes_the_side_lobes_of_a_lone_source():
    rng = np.random.default_rng(22)
    pos = positions("manyears_robot8")
    tables = sp.make_tables(pos, 48000, 1024)
    u = random_directions(12, rng)
    x = np.concatenate([plane_wave(pos, v, 48000, 1024, 1, rng) for v in u])
    x = (x + sensor_noise(x.shape, 20, rng)).astype(np.complex64)
    out = sp.srp_phat(x, None, tables, detection=Detection(count=2), removal="clean")
    assert np.all(angle_deg(out[:, 0, :3], u) < 1.0)
    # this array's strongest side lobe is about 0.27 of the peak; after the removal little is left anywhere
    assert np.all(out[:, 1, 3] < 0.1 * out[:, 0, 3]), out[:, :2, 3]


def test_smoothing_lifts_a_talker_above_diffuse_noise_and_is_batch_invariant():
    rng = np.random.default_rng(23)
    pos = positions("cube8")
    tables = sp.make_tables(pos, 48000, 1024)
    u = np.array([0.2, -0.9, 0.4]) / np.linalg.norm([0.2, -0.9, 0.4])
    # -10 dB per microphone and bin: single frames miss the talker one time in three
    x = 0.3 * plane_wave(pos, u, 48000, 1024, 80, rng) + sensor_noise((80, 8, 513), 0, rng)
    x = x.astype(np.complex64)
    raw = sp.srp_phat(x, None, tables, detection=Detection(count=1))
    smooth = sp.srp_phat(x, None, tables, detection=Detection(count=1),
                         smoother=sp.CrossSpectrumSmoother(28, tables.bins.size, 0.8))
    hit_raw = np.mean(angle_deg(raw[10:, 0, :3], u) < 5)
    hit_smooth = np.mean(angle_deg(smooth[10:, 0, :3], u) < 5)
    assert hit_raw < 0.8 and hit_smooth > 0.98, (hit_raw, hit_smooth)          # 0.67 and 1.0
    # the state carries over from call to call: frame by frame gives the same bits
    sm = sp.CrossSpectrumSmoother(28, tables.bins.size, 0.8)
    parts = np.concatenate([sp.srp_phat(x[i:i + 1], None, tables, detection=Detection(count=1), smoother=sm)
                            for i in range(len(x))])
    np.testing.assert_array_equal(parts, smooth)


def test_projection_needs_single_frames():
    arr = MicArray.from_param("cube8")
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    x = np.zeros((2, 8, 513), np.complex64)
    with pytest.raises(BlockError, match="smoothing"):
        run_block(SrpPhat(removal="projection"), {"spectra": x}, meta)
    out = run_block(SrpPhat(removal="projection", smoothing=0.0), {"spectra": x}, meta)["potentials"]
    assert out.shape == (2, 4, 5)


def _recording(pos, fs, seconds, snr_db, rng):
    """White noise from one direction plus white sensor noise, delayed exactly (long FFT)."""
    n = int(seconds * fs)
    u = np.array([0.6, -0.6, 0.5])
    u /= np.linalg.norm(u)
    s = np.fft.rfft(rng.standard_normal(n))
    w = 2 * np.pi * np.fft.rfftfreq(n, 1 / fs)
    tau = -(pos @ u) / C
    x = np.fft.irfft(s[None] * np.exp(-1j * w[None] * tau[:, None]), n)
    return x + 10 ** (-snr_db / 20) * rng.standard_normal(x.shape), u


def _stft(x, n, hop):
    w = np.sin(np.pi * (np.arange(n) + 0.5) / n)
    frames = [x[:, i - n:i] for i in range(n, x.shape[1] + 1, hop)]
    return np.fft.rfft(np.stack(frames) * w, axis=-1).astype(np.complex64)


def test_energy_scale_does_not_depend_on_sample_rate_frame_length_or_band():
    rng = np.random.default_rng(11)
    pos = positions("cube8")
    energies = {}
    for fs in (16000, 48000):
        x, u = _recording(pos, fs, 0.5, 0.0, rng)
        for n in (512, 1024):
            for band in ((100.0, 4000.0), (300.0, 3000.0)):
                tables = sp.make_tables(pos, fs, n, Band(f_low=band[0], f_high=band[1]))
                out = sp.srp_phat(_stft(x, n, n // 2), None, tables, detection=Detection(count=1))
                assert np.all(angle_deg(out[:, 0, :3], u) < 3.0)
                energies[fs, n, band] = float(out[:, 0, 3].mean())
    values = np.array(list(energies.values()))
    assert values.max() / values.min() < 1.1, energies
    assert 0.2 < values.mean() < 0.8          # 0 dB per bin: partly coherent


def test_probabilities_follow_eq_6():
    e = np.array([[0.0, 9, 9, 9, 9], [0.035, 0, 0, 0, 0], [0.07, 0, 0, 0, 0], [0.14, 0, 0, 0, 0]])
    p = sp.probabilities(e, 0.07)
    np.testing.assert_allclose(p[:, 0], [0.0, 0.125, 0.5, 0.875], atol=1e-6)
    np.testing.assert_allclose(p[0, 1:], [0.3, 0.16, 0.03, 0.01], atol=1e-7)


def test_probabilities_of_one_frame_are_the_rows_of_many():
    # a frame alone takes a scalar path (live runs): it must give the bits of the array path
    rng = np.random.default_rng(0)
    e = (rng.random((500, 4)) * 0.004).astype(np.float32)
    e[::7, 0] = 0
    e[3, 0], e[5, 0], e[9, 0] = -1, 0.0015, 1e-20
    for e_t in (0.0015, 0.1):
        whole = sp.probabilities(e, e_t)
        rows = np.concatenate([sp.probabilities(e[i:i + 1], e_t) for i in range(len(e))])
        assert np.array_equal(whole, rows)


def test_block_batches_give_bit_identical_results():
    rng = np.random.default_rng(3)
    arr = MicArray.from_param("manyears_robot8")
    u = random_directions(20, rng)
    x = np.concatenate([plane_wave(arr.positions, v, 48000, 1024, 1, rng) for v in u])
    x = (x + sensor_noise(x.shape, 5, rng)).astype(np.complex64)
    w = rng.uniform(0, 1, x.shape).astype(np.float32)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    whole = run_block(SrpPhat(count=3), {"spectra": x, "weights": w}, meta)["potentials"]
    assert whole.shape == (20, 3, 5) and whole.dtype == np.float32
    for batch in (1, 7):
        part = run_block(SrpPhat(count=3), {"spectra": x, "weights": w}, meta, batch=batch)["potentials"]
        np.testing.assert_array_equal(part, whole)
    assert run_block(SrpPhat(), {"spectra": x[:0], "weights": w[:0]}, meta)["potentials"].shape[0] == 0


def test_block_uses_its_array_parameter_and_the_stream_rate():
    rng = np.random.default_rng(4)
    u = np.array([0.0, 0.6, 0.8])
    x = plane_wave(np.array(TETRA4), u, 16000, 512, 3, rng).astype(np.complex64)
    meta = StreamMeta(sample_rate=16000, hop=256, frame_length=512)
    out = run_block(SrpPhat(array=TETRA4), {"spectra": x}, meta)["potentials"]
    assert np.all(angle_deg(out[:, 0, :3], u) < 0.5)
    with pytest.raises(BlockError, match="array"):
        SrpPhat().derive(meta)
    with pytest.raises(BlockError, match="sample_rate"):
        SrpPhat(array="cube8").derive(StreamMeta())


def test_geometry_uncertainty_max_filter():
    pos = positions("cube8")
    tables = sp.make_tables(pos, 48000, 1024, position_sigma=0.004, speed_sigma=3.0)
    rng = np.random.default_rng(8)
    r = rng.standard_normal((2, len(tables.pairs), tables.lags)).astype(np.float32)
    got = sp.max_filter(r, tables)
    d = np.linalg.norm(pos[tables.pairs[:, 1]] - pos[tables.pairs[:, 0]], axis=1)
    sig = np.sqrt(2 * 0.004 ** 2 / C ** 2 + (d * 3.0 / C ** 2) ** 2)
    half = np.ceil(2 * sig / tables.lag_step).astype(int)
    for p in (0, 5, 27):
        for lag in (0, 7, tables.lags // 2, tables.lags - 1):
            lo, hi = max(0, lag - half[p]), min(tables.lags, lag + half[p] + 1)
            np.testing.assert_array_equal(got[:, p, lag], r[:, p, lo:hi].max(axis=1))
    # a wave from a slightly wrong geometry is still found, within a few degrees
    u = np.array([0.3, 0.9, 0.3]) / np.linalg.norm([0.3, 0.9, 0.3])
    x = plane_wave(pos + rng.normal(0, 0.004, pos.shape), u, 48000, 1024, 4, rng).astype(np.complex64)
    out = sp.srp_phat(x, None, tables, detection=Detection(count=1))
    assert np.all(angle_deg(out[:, 0, :3], u) < 3.0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_pair_sum_gives_the_bits_of_numpys_sum_over_a_contiguous_axis(dtype):
    rng = np.random.default_rng(12)
    for n in (1, 3, 7, 8, 13, 28, 120, 131):
        # magnitudes spread over many octaves, so that any other order of the additions rounds differently
        x = (rng.standard_normal((n, 5, 7)) * np.exp(3 * rng.standard_normal((n, 5, 7)))).astype(dtype)
        want = np.ascontiguousarray(np.moveaxis(x, 0, -1)).sum(axis=-1)
        np.testing.assert_array_equal(sp.pair_sum(x), want)
        np.testing.assert_array_equal(sp.pair_sum(x.copy(), overwrite=True), want)


def test_coarse_bounds_are_the_sums_of_each_pairs_maxima_over_its_cells_lags():
    rng = np.random.default_rng(13)
    tables = sp.make_tables(positions("cube8"), 48000, 1024)
    p, lags = len(tables.pairs), tables.lags
    r = rng.standard_normal((5, p, lags)).astype(np.float32)
    lag = tables.fine_index - np.arange(p) * lags                   # (G, P): the lag below each delay
    cells = tables.grid.members
    lo, hi = lag[cells].min(axis=1), lag[cells].max(axis=1) + 1      # (Gc, P): linear interpolation reads both
    peak = np.empty((5, len(cells), p), np.float32)
    for c in range(len(cells)):
        for q in range(p):
            peak[:, c, q] = r[:, q, lo[c, q]:hi[c, q] + 1].max(axis=1)
    np.testing.assert_array_equal(sp._coarse_bounds(r, tables), peak.sum(axis=-1))
    # and they bound every fine point of their cell
    e = sp._sample_fine(r, tables, np.broadcast_to(np.arange(tables.grid.fine.size), (5, tables.grid.fine.size)))
    assert np.all(e[:, cells] <= sp._coarse_bounds(r, tables)[:, :, None] + 1e-5)


def test_energy_alone_is_the_energy_of_the_newton_step():
    rng = np.random.default_rng(14)
    tables = sp.make_tables(positions("manyears_robot8"), 48000, 1024)
    r = rng.standard_normal((9, len(tables.pairs), tables.lags)).astype(np.float32)
    u = random_directions(9, rng)
    e1, e2 = sp_grid.tangent_basis(u)
    base = sp._pair_frame_offsets(tables, 9, tables.lags)
    full = sp._energy_derivatives(r, u, e1, e2, tables, base)
    np.testing.assert_array_equal(sp._energy_at(r, u, tables, base), full[0])
    np.testing.assert_allclose(full[0], sp._sample_cubic(r, sp._lag_positions(u[:, None, :], tables))[:, 0],
                               rtol=1e-5, atol=1e-5)


def _spherical_wave(pos: np.ndarray, source: np.ndarray, frames: int, rng: np.random.Generator) -> np.ndarray:
    """Spectra ``(T, M, K)`` at 48 kHz, N 1024, of white noise from a point ``source`` (m) at finite distance."""
    delay = np.linalg.norm(source[None, :] - pos, axis=1) / C
    w = 2 * np.pi * np.arange(513) * 48000 / 1024
    s = rng.standard_normal((frames, 1, 513)) + 1j * rng.standard_normal((frames, 1, 513))
    return s * np.exp(-1j * w[None, None, :] * delay[None, :, None])


def test_near_field_steering_finds_a_near_talker_on_the_robot_array():
    # moving scene A's talker, 1.64 m from the robot array's centroid: the far-field model finds it 2.5 degrees
    # away (az 45.9, el 23.6 for 43.7, 22.4); steering to spherical waves from 1.6 m finds it within 0.3
    rng = np.random.default_rng(2)
    arr = MicArray.from_param("manyears_robot8")
    truth = _direction(43.66, 22.42)
    source = arr.positions.mean(axis=0) + 1.64 * truth
    x = (_spherical_wave(arr.positions, source, 12, rng) + sensor_noise((12, 8, 513), 30, rng)).astype(np.complex64)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    far = run_block(SrpPhat(count=2, smoothing=0.0), {"spectra": x}, meta)["potentials"]
    near = run_block(SrpPhat(count=2, smoothing=0.0, source_distance=1.6), {"spectra": x}, meta)["potentials"]
    assert np.all(angle_deg(far[:, 0, :3], truth) > 2.0)
    assert np.all(angle_deg(near[:, 0, :3], truth) < 0.3), angle_deg(near[:, 0, :3], truth)
    assert np.all(near[:, 0, 3] > far[:, 0, 3])          # the matched model collects more of the coherence
    for batch in (1, 5):
        part = run_block(SrpPhat(count=2, smoothing=0.0, source_distance=1.6), {"spectra": x}, meta,
                         batch=batch)["potentials"]
        np.testing.assert_array_equal(part, near)


@pytest.mark.parametrize("f_high", [4000.0, 8000.0])
def test_near_field_steering_keeps_the_high_band_usable_on_a_large_array(f_high):
    # the robot array spans 0.7 m: at 1.6 m the plane-wave model's delays are off by a good part of a period
    # above 4 kHz, so the far-field search wanders (median 3.6 deg at 8 kHz); the near-field one does not
    pos = positions("manyears_robot8")
    rng = np.random.default_rng(3)
    u = random_directions(150, rng)
    delay = np.linalg.norm(pos.mean(axis=0) + 1.6 * u[:, None, :] - pos[None], axis=2) / C
    w = 2 * np.pi * np.arange(513) * 48000 / 1024
    x = np.exp(-1j * w[None, None, :] * delay[:, :, None]).astype(np.complex64)
    err = {}
    for distance in (None, 1.6):
        tables = sp.make_tables(pos, 48000, 1024, Band(f_high=f_high), near_field=NearField(source_distance=distance))
        err[distance] = angle_deg(sp.srp_phat(x, None, tables, detection=Detection(count=1))[:, 0, :3], u)
    assert np.median(err[1.6]) < 0.05 and np.percentile(err[1.6], 95) < 0.5, np.percentile(err[1.6], [50, 95])
    assert np.median(err[None]) > 1.0


def test_near_field_refinement_derivatives_match_finite_differences():
    rng = np.random.default_rng(15)
    pos = positions("manyears_robot8")
    tables = sp.make_tables(pos, 48000, 1024, near_field=NearField(source_distance=1.6))
    # a smooth correlation map: low-pass random correlations
    n = 30
    raw = rng.standard_normal((n, len(tables.pairs), tables.lags))
    kernel = np.exp(-0.5 * (np.arange(-12, 13) / 4.0) ** 2)
    r = np.apply_along_axis(lambda v: np.convolve(v, kernel, "same"), 2, raw).astype(np.float32)
    u = random_directions(n, rng)
    e1, e2 = sp_grid.tangent_basis(u)
    base = sp._pair_frame_offsets(tables, n, tables.lags)
    val, g1, g2, h11, h12, h22 = sp._energy_derivatives(r, u, e1, e2, tables, base)
    np.testing.assert_allclose(val, sp._energy_at(r, u, tables, base), rtol=1e-12)

    def energy(x1, x2):
        v = u + x1 * e1 + x2 * e2
        return sp._energy_at(r, v / np.linalg.norm(v, axis=1, keepdims=True), tables, base)

    h = 1e-4
    fd = {"g1": (energy(h, 0) - energy(-h, 0)) / (2 * h), "g2": (energy(0, h) - energy(0, -h)) / (2 * h),
          "h11": (energy(h, 0) - 2 * val + energy(-h, 0)) / h ** 2,
          "h22": (energy(0, h) - 2 * val + energy(0, -h)) / h ** 2,
          "h12": (energy(h, h) - energy(h, -h) - energy(-h, h) + energy(-h, -h)) / (4 * h * h)}
    got = {"g1": g1, "g2": g2, "h11": h11, "h22": h22, "h12": h12}
    for name, want in fd.items():
        # the interpolation is piecewise cubic: a step that crosses a lag has another second derivative, so a
        # few second differences may be off; the rest agree to the rounding of the differences
        close = np.isclose(got[name], want, rtol=1e-3, atol=1e-3 * np.abs(want).max())
        assert close.mean() >= (1.0 if name.startswith("g") else 0.85), (name, got[name][~close], want[~close])


def test_near_field_removal_lets_the_second_talker_be_found():
    # two talkers 1.6 m from the robot array; after the first is found and removed (CLEAN, with the
    # near-field steering vectors) the second search finds the other one, not what is left of the first
    rng = np.random.default_rng(4)
    arr = MicArray.from_param("manyears_robot8")
    centre = arr.positions.mean(axis=0)
    a, b = _direction(40.0, 15.0), _direction(-70.0, 5.0)
    x = (_spherical_wave(arr.positions, centre + 1.6 * a, 10, rng)
         + 0.7 * _spherical_wave(arr.positions, centre + 1.6 * b, 10, rng)
         + sensor_noise((10, 8, 513), 30, rng)).astype(np.complex64)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    out = run_block(SrpPhat(count=2, smoothing=0.0, source_distance=1.6), {"spectra": x}, meta)["potentials"]
    found = [min(angle_deg(out[:, q, :3], a).max(), angle_deg(out[:, q, :3], b).max()) for q in range(2)]
    assert max(found) < 1.5, found
    assert np.all(np.minimum(angle_deg(out[:, 0, :3], a), angle_deg(out[:, 0, :3], b)) < 1.5)
    assert np.all(angle_deg(out[:, 0, :3], out[:, 1, :3]) > 60)


def test_far_away_near_field_steering_is_the_plane_wave_model():
    pos = positions("cube8")
    u = random_directions(50, np.random.default_rng(5))
    plane = sp.make_tables(pos, 48000, 1024)
    far = sp.make_tables(pos, 48000, 1024, near_field=NearField(source_distance=1e6))
    np.testing.assert_allclose(far.pair_delays(u), plane.pair_delays(u), atol=1e-10)
    np.testing.assert_array_equal(far.fine_index, plane.fine_index)


def test_a_source_distance_inside_the_array_is_refused_with_the_reason():
    arr = MicArray.from_param("manyears_robot8")
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    x = np.ones((1, 8, 513), np.complex64)
    with pytest.raises(BlockError, match="parameter 'source_distance' 0.3 m puts the sources inside the array"):
        run_block(SrpPhat(source_distance=0.3), {"spectra": x}, meta)
