"""MUSIC: the same ports as SrpPhat, finds sources, batches do not matter."""

import numpy as np
from loc_planewave import angle_deg, plane_wave, sensor_noise

from flowears.arrays import MicArray
from flowears.block import StreamMeta
from flowears.blocks.loc import Music, SrpPhat
from flowears.testing import run_block


def test_music_is_a_drop_in_for_srp_phat():
    for name in ("spectra", "weights"):
        assert Music.inputs[name].type == SrpPhat.inputs[name].type
    assert Music.outputs["potentials"].type == SrpPhat.outputs["potentials"].type
    assert list(Music.inputs) == list(SrpPhat.inputs)


def test_music_finds_two_sources_and_batches_do_not_matter():
    rng = np.random.default_rng(0)
    arr = MicArray.from_param("cube8")
    a = np.array([0.7, 0.7, 0.2])
    b = np.array([-0.4, 0.8, -0.45])
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    x = plane_wave(arr.positions, a, 48000, 1024, 12, rng) + 0.8 * plane_wave(arr.positions, b, 48000, 1024, 12, rng)
    x = (x + sensor_noise(x.shape, 15, rng)).astype(np.complex64)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    out = run_block(Music(count=2, level=3), {"spectra": x}, meta)["potentials"]
    assert out.shape == (12, 2, 5) and out.dtype == np.float32
    late = out[6:]
    found = np.minimum(angle_deg(late[:, :, :3], a[None, None]), angle_deg(late[:, :, :3], b[None, None]))
    assert found.max() < 2.0
    assert np.all(angle_deg(late[:, 0, :3], late[:, 1, :3]) > 30)        # one each
    assert np.all(late[:, 0, 3] > 0.2)                                     # SRP-scale coherence
    np.testing.assert_allclose(late[:, 1, 4], 0.3)
    part = run_block(Music(count=2, level=3), {"spectra": x}, meta, batch=1)["potentials"]
    np.testing.assert_array_equal(part, out)


def test_music_single_source_on_a_robot_array_at_full_resolution():
    rng = np.random.default_rng(1)
    arr = MicArray.from_param("manyears_robot8")
    u = np.array([0.2, -0.9, 0.4])
    u /= np.linalg.norm(u)
    x = plane_wave(arr.positions, u, 48000, 1024, 4, rng)
    x = (x + sensor_noise(x.shape, 10, rng)).astype(np.complex64)
    w = np.full(x.shape, 0.8, np.float32)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    out = run_block(Music(count=1, signals=1), {"spectra": x, "weights": w}, meta)["potentials"]
    assert angle_deg(out[-1, 0, :3], u) < 1.0


# ----------------------------------------------------------------------------------- the MUSIC family
import pytest  # noqa: E402

from flowears.blocks.loc.groups import Detection, SearchGrid  # noqa: E402
from flowears.blocks.loc.music import MusicState, music  # noqa: E402
from flowears.blocks.loc.srp_phat import make_tables  # noqa: E402

METHODS = ("sevd", "gevd", "gsvd")


def test_music_takes_srp_phats_parameters():
    # a swap is one line: every parameter SrpPhat shares with Music has the same name, type and default
    shared = ("array", "count", "e_t", "probabilities", "f_low", "f_high", "level", "coarse_level", "speed_of_sound",
              "oversample", "candidates", "max_cells", "refine", "source_distance")
    for name in shared:
        a, b = SrpPhat.params[name], Music.params[name]
        assert (a.default, a.type) == (b.default, b.type), name


def _fan_and_talker(rng, frames=40, quiet=20):
    """A fan (louder, always on) from one direction, a talker from another after ``quiet`` frames; weights say
    noise only (0.04) before the talker starts and 0.8 after, as noise.SnrWeight would."""
    arr = MicArray.from_param("cube8")
    fan, talker = np.array([0.6, -0.6, -0.5]), np.array([-0.3, 0.9, 0.3])
    fan, talker = fan / np.linalg.norm(fan), talker / np.linalg.norm(talker)
    x = plane_wave(arr.positions, fan, 48000, 1024, frames, rng, gain=2.0)
    x[quiet:] += plane_wave(arr.positions, talker, 48000, 1024, frames - quiet, rng)
    x = (x + sensor_noise(x.shape, 20, rng)).astype(np.complex64)
    w = np.full(x.shape, 0.04, np.float32)
    w[quiet:] = 0.8
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    return x, w, meta, fan, talker


@pytest.mark.parametrize("method", ["gevd", "gsvd"])
def test_noise_correlation_whitens_a_louder_directional_noise(method):
    rng = np.random.default_rng(3)
    x, w, meta, fan, talker = _fan_and_talker(rng)
    late = slice(30, None)
    plain = run_block(Music(count=1, signals=1, level=3), {"spectra": x, "weights": w}, meta)["potentials"]
    assert np.all(angle_deg(plain[late, 0, :3], fan) < 2.0)              # SEVD: the strongest is the fan
    # the fan alone for 20 frames (0.2 s): K learnt with a time constant shorter than that
    got = run_block(Music(method=method, count=1, signals=1, level=3, noise_window=0.05),
                    {"spectra": x, "weights": w}, meta)["potentials"]
    assert np.all(angle_deg(got[late, 0, :3], talker) < 2.0)             # whitened: the talker
    # without weights nothing says where the noise is alone: K stays the identity, the method is SEVD
    bare = run_block(Music(method=method, count=1, signals=1, level=3), {"spectra": x}, meta)["potentials"]
    ref = run_block(Music(count=1, signals=1, level=3), {"spectra": x}, meta)["potentials"]
    np.testing.assert_allclose(angle_deg(bare[late, 0, :3], ref[late, 0, :3]), 0, atol=0.05)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_finds_two_sources_near_field_and_batches_do_not_matter(method):
    rng = np.random.default_rng(4)
    x, w, meta, fan, talker = _fan_and_talker(rng, frames=36, quiet=12)
    block = dict(method=method, count=3, level=3, f_high=6000.0, source_distance=1.6)
    # the plane waves of the synthetic scene, found with near-field steering for 1.6 m (on the centrosymmetric
    # cube the model's error leaves the maxima in place); GEVD and GSVD whiten the fan they learnt while it was
    # alone, so only SEVD is asked to find it
    out = run_block(Music(**block), {"spectra": x, "weights": w}, meta)["potentials"]
    late = out[24:]
    for u in (talker, fan) if method == "sevd" else (talker,):
        near = np.min(angle_deg(late[:, :2, :3], u[None, None]), axis=1)
        assert np.median(near) < 1.5 and near.max() < 5.0
    np.testing.assert_allclose(late[:, 1:, 4], np.broadcast_to([0.3, 0.16], (12, 2)))
    for batch in (1, 5):
        part = run_block(Music(**block), {"spectra": x, "weights": w}, meta, batch=batch)["potentials"]
        np.testing.assert_array_equal(part, out)


@pytest.mark.parametrize("method", METHODS)
def test_coarse_to_fine_search_equals_the_exhaustive_one(method):
    rng = np.random.default_rng(5)
    x, w, meta, _, _ = _fan_and_talker(rng, frames=24, quiet=8)
    positions = meta.array.positions
    runs = []
    for exhaustive in (False, True):
        state = MusicState(make_tables(positions, 48000, 1024), method, bins=24)
        grid = SearchGrid(search="exhaustive" if exhaustive else "hierarchical")
        runs.append(music(x, w, state, Detection(count=2), grid))
    apart = angle_deg(runs[0][:, 0, :3], runs[1][:, 0, :3])
    assert np.median(apart) < 0.01 and apart.max() < 0.5


def test_music_rejects_an_unknown_method():
    with pytest.raises(Exception, match="must be one of"):
        Music(method="svd")
