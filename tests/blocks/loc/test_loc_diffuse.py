"""Diffuse-field removal: the coherent-to-diffuse algebra, and a planar board's elevation in diffuse sound."""

import numpy as np
from loc_planewave import C, plane_wave, random_directions

from flowears.arrays import MicArray
from flowears.blocks.loc import srp_phat as sp
from flowears.blocks.loc.diffuse import diffuse_coherence, remove_diffuse
from flowears.blocks.loc.groups import Band, Detection
from flowears.blocks.loc.planar import fold_to_side, planar_normal


def _cross(gamma: np.ndarray, mag: float = 2.0) -> np.ndarray:
    """``(3, 1, 1, K)`` cross-spectra of coherence ``gamma`` and magnitude sum ``mag``."""
    g = np.asarray(gamma, np.complex64)
    return np.stack([mag * g.real, mag * g.imag, np.full(g.shape, mag)]).astype(np.float32)[:, None, None, :]


def test_the_direct_part_and_its_weight_are_recovered_from_a_mixed_coherence():
    diffuse = np.array([0.95, 0.6, 0.1, -0.2, 0.0], np.float32)[None, None, :]
    phase = np.array([0.3, -1.2, 2.5, 0.7, -2.9])
    for w in (0.0, 0.25, 0.6, 1.0):
        cross = _cross(w * np.exp(1j * phase) + (1 - w) * diffuse[0, 0])
        remove_diffuse(cross, diffuse)
        np.testing.assert_allclose(cross[2, 0, 0], 2 * w, atol=5e-3)
        np.testing.assert_allclose(cross[0, 0, 0] + 1j * cross[1, 0, 0], 2 * w * np.exp(1j * phase), atol=5e-3)


def test_the_diffuse_coherence_is_a_sinc_of_the_pair_distance():
    pair = np.array([[0.1 / C, 0.0, 0.0]])
    omega = 2 * np.pi * np.array([0.0, C / 0.2, C / 0.1])   # w d / c = 0, pi, 2 pi
    np.testing.assert_allclose(diffuse_coherence(pair, omega)[0, 0], [1.0, 0.0, 0.0], atol=1e-6)


def _diffuse_field(positions, fs, n, frames, rng, waves=300, gain=1.0):
    """An isotropic field: many plane waves from uniformly random directions, equal power in total."""
    x = 0
    for u in random_directions(waves, rng):
        x = x + plane_wave(positions, u, fs, n, frames, rng, gain / np.sqrt(waves))
    return x


def _elevation(pos, el_deg, diffuse_gain, removal, seed=3):
    """Median elevation (deg) a planar board finds for white noise from ``el_deg`` in a diffuse field."""
    rng = np.random.default_rng(seed)
    fs, n, frames = 16000, 512, 60
    el = np.radians(el_deg)
    x = plane_wave(pos, np.array([np.cos(el), 0.0, np.sin(el)]), fs, n, frames, rng)
    x = x + _diffuse_field(pos, fs, n, frames, rng, gain=diffuse_gain)
    tables = sp.make_tables(pos, fs, n, Band(f_low=100, f_high=8000))
    smoother = sp.CrossSpectrumSmoother(tables.pairs.shape[0], tables.bins.size, float(np.exp(-1 / (62.5 * 0.2))))
    diffuse = diffuse_coherence(tables.pair_vectors, tables.omega) if removal else None
    p = sp.srp_phat(x, None, tables, Detection(count=1), smoother=smoother, diffuse=diffuse)
    p = fold_to_side(p, planar_normal(pos))[20:, 0, :3]       # after the smoothing's start
    return float(np.median(np.degrees(np.arcsin(p[:, 2]))))


def test_a_small_planar_board_is_pulled_up_by_diffuse_sound_and_the_removal_takes_most_of_it_back():
    pos = MicArray.from_param("respeaker_4mic_hat").positions    # 4.6 cm across
    for el in (20.0, 40.0):                                      # direct-to-diffuse ratio -9.5 dB
        plain, removed = _elevation(pos, el, 3.0, False), _elevation(pos, el, 3.0, True)
        assert abs(removed - el) < 2.5, (el, plain, removed)
        assert abs(removed - el) < abs(plain - el), (el, plain, removed)
        if el == 20.0:
            assert plain > 23.0, plain                           # the pull itself: towards the normal
