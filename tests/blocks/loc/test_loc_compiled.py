"""The C kernels (blocks/loc/_refine.c) give the numpy path's bits: grid search and refinement, plane waves and
near-field steering."""

import numpy as np
import pytest
from loc_planewave import TETRA4, plane_wave, random_directions, sensor_noise

from flowears.arrays import MicArray
from flowears.block import StreamMeta
from flowears.blocks.geometry import NearField
from flowears.blocks.loc import SrpPhat, compiled
from flowears.blocks.loc import srp_phat as sp
from flowears.blocks.loc.groups import Band, SearchGrid
from flowears.testing import run_block

pytestmark = pytest.mark.skipif(not compiled.available(), reason="the C kernel is not built (pip install -e .)")

CASES = [("cube8", 48000, 1024, None), ("cube8", 48000, 1024, 1.6), ("manyears_robot8", 48000, 1024, 1.6),
         ("tetra4", 16000, 512, None), ("tetra4", 16000, 512, 0.5)]


def positions(name: str) -> np.ndarray:
    return np.array(TETRA4) if name == "tetra4" else MicArray.from_param(name).positions


def frames(pos: np.ndarray, fs: int, n: int, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = np.concatenate([plane_wave(pos, v, fs, n, 1, rng) for v in random_directions(count, rng)])
    x = (x + sensor_noise(x.shape, 0, rng)).astype(np.complex64)
    return x, rng.uniform(0, 1, x.shape).astype(np.float32)


@pytest.mark.parametrize("name,fs,n,distance", CASES)
def test_refinement_bits_equal_numpy(name: str, fs: int, n: int, distance: float | None) -> None:
    pos = positions(name)
    tables = sp.make_tables(pos, fs, n, Band(f_high=6000), SearchGrid(), NearField(source_distance=distance))
    x, w = frames(pos, fs, n, 40, 1)
    cross = sp.cross_spectra(sp.weighted_phat(x, w, tables.bins), tables)
    r = sp.correlations(cross[0], cross[1], tables)
    rng = np.random.default_rng(2)
    starts = [tables.grid.fine.points[rng.integers(0, tables.grid.fine.size, r.shape[0])],  # anywhere
              sp.search(r, tables, refine=False)[0]]                                          # at the peaks
    for u0 in starts:
        for steps in (0, 1, 3, 5):
            want = sp._refine_numpy(r, u0, tables, steps)
            got = compiled.refine(r, u0, tables, steps)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
            assert got[1].dtype == np.float32
    empty = compiled.refine(r[:0], u0[:0], tables)
    assert empty[0].shape == (0, 3) and empty[1].shape == (0,)


@pytest.mark.parametrize("name,fs,n,distance", CASES)
@pytest.mark.parametrize("candidates,max_cells", [(2, 4), (1, 3), (3, 12), (2, 162)])
def test_grid_search_bits_equal_numpy(name: str, fs: int, n: int, distance: float | None, candidates: int,
                                      max_cells: int) -> None:
    pos = positions(name)
    tables = sp.make_tables(pos, fs, n, Band(f_high=6000), SearchGrid(), NearField(source_distance=distance))
    x, w = frames(pos, fs, n, 30, 3)
    x[3] = 0                                   # a silent frame: every bound ties
    cross = sp.cross_spectra(sp.weighted_phat(x, w, tables.bins), tables)
    r = sp.correlations(cross[0], cross[1], tables)
    bound = sp._coarse_bounds(r, tables)
    np.testing.assert_array_equal(compiled.coarse_bounds(r, tables), bound)
    np.testing.assert_array_equal(compiled.coarse_bounds(r[5:6], tables), bound[5:6])
    cap = min(max_cells, bound.shape[1])
    order = np.argsort(-bound, axis=1, kind="stable")[:, :cap]
    got = compiled.fine_search(r, tables, bound, order, candidates)
    np.testing.assert_array_equal(got, sp._branch_and_bound(r, tables, bound, order, candidates))


@pytest.mark.parametrize("name,fs,n,distance", CASES)
def test_removal_bits_equal_numpy(name: str, fs: int, n: int, distance: float | None,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    pos = positions(name)
    tables = sp.make_tables(pos, fs, n, Band(f_high=6000), SearchGrid(), NearField(source_distance=distance))
    x, w = frames(pos, fs, n, 20, 4)
    x[2] = 0                                   # a silent frame: no weight at all
    cross = sp.cross_spectra(sp.weighted_phat(x, w, tables.bins), tables)
    weight_mean = sp.mean_weights(cross[2])
    u, e = sp.search(sp.correlations(cross[0], cross[1], tables), tables)
    e[5] = -1.0                                # a negative energy removes nothing
    native = cross.copy()
    sp.remove_source(native, u, e, tables, weight_mean)
    monkeypatch.setattr(compiled, "clean", lambda *args, **kwargs: False)
    plain = cross.copy()
    sp.remove_source(plain, u, e, tables, weight_mean)
    np.testing.assert_array_equal(native, plain)
    assert not np.array_equal(native, cross)


def test_block_outputs_equal_with_and_without_the_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    arr = MicArray.from_param("cube8")
    x, w = frames(arr.positions, 48000, 1024, 12, 5)
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, array=arr)
    block = {"count": 4, "source_distance": 1.6, "f_high": 6000, "reestimate": 1}
    native = run_block(SrpPhat(**block), {"spectra": x, "weights": w}, meta, batch=1)["potentials"]
    for name in ("refine", "coarse_bounds", "fine_search"):
        monkeypatch.setattr(compiled, name, lambda *args, **kwargs: None)
    monkeypatch.setattr(compiled, "clean", lambda *args, **kwargs: False)
    plain = run_block(SrpPhat(**block), {"spectra": x, "weights": w}, meta, batch=5)["potentials"]
    np.testing.assert_array_equal(native, plain)


def test_large_arrays_fall_back_to_numpy() -> None:
    ring = np.stack([np.cos(np.arange(17) * 0.37), np.sin(np.arange(17) * 0.37), 0.05 * (np.arange(17) % 3)], 1)
    tables = sp.make_tables(0.1 * ring, 16000, 512)
    assert tables.pairs.shape[0] > compiled.MAX_PAIRS
    r = np.zeros((1, tables.pairs.shape[0], tables.lags), np.float32)
    assert compiled.refine(r, np.array([[1.0, 0.0, 0.0]]), tables) is None
    assert compiled.fine_search(r, tables, np.zeros((1, 162), np.float32), np.zeros((1, 4), np.int64), 2) is None
    assert compiled.coarse_bounds(r, tables) is None


@pytest.mark.parametrize("name,fs,n,distance", CASES)
@pytest.mark.parametrize("smoothing,diffuse", [(0.0, False), (0.9, False), (0.9, True), (0.0, True)])
def test_front_bits_equal_numpy(name: str, fs: int, n: int, distance: float | None, smoothing: float,
                                diffuse: bool) -> None:
    """Whitening, weighting, pair products, smoothing and diffuse removal: the kernel's frames are numpy's."""
    from flowears.blocks.loc.diffuse import EPS as DIFFUSE_EPS
    from flowears.blocks.loc.diffuse import diffuse_coherence, remove_diffuse

    pos = positions(name)
    tables = sp.make_tables(pos, fs, n, Band(f_high=6000), SearchGrid(), NearField(source_distance=distance))
    x, w = frames(pos, fs, n, 12, 4)
    w[0, 0, :40] = 0.0                               # weights that count for nothing, and a NaN spectrum bin
    w[1, 1, 5] = 5e-7
    x[2, 3, int(tables.bins[3])] = np.nan
    gamma = diffuse_coherence(tables.pair_vectors, tables.omega) if diffuse else None
    p, kb = tables.pairs.shape[0], tables.bins.size
    ref_s, ker_s = (sp.CrossSpectrumSmoother(p, kb, smoothing) for _ in range(2))
    for weights in (w, None):
        for f in range(x.shape[0]):
            want = sp.cross_spectra(sp.weighted_phat(x[f:f + 1], None if weights is None else weights[f:f + 1],
                                                     tables.bins), tables)
            ref_s.process(want)
            if gamma is not None:
                remove_diffuse(want, gamma)
            got = compiled.front(x[f:f + 1], None if weights is None else weights[f:f + 1], tables, ker_s, gamma,
                                 sp.EPS, DIFFUSE_EPS)
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(ker_s.state, ref_s.state)
