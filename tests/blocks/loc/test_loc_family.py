"""The localizer family: every localizer takes the same groups, and steers with the separators' model."""

from __future__ import annotations

import numpy as np
import pytest

from flowears.arrays import SPEED_OF_SOUND, MicArray
from flowears.blocks.geometry import NearField, path_lengths
from flowears.blocks.loc import Music, SrpPhat
from flowears.blocks.loc import srp_phat as sp
from flowears.blocks.loc.groups import Band, Detection, DiffuseField, SearchGrid

LOCALIZERS = [SrpPhat, Music]


def test_every_localizer_takes_the_same_groups():
    want = {"detection": Detection, "band": Band, "grid": SearchGrid, "near_field": NearField,
            "diffuse_field": DiffuseField}
    for cls in LOCALIZERS:
        assert {name: uses.group for name, uses in cls.groups.items()} == want, cls
    # SrpPhat uses every shared parameter; MUSIC accepts the diffuse removal and says why it has no use for it
    assert not any(decl.ignored for decl in SrpPhat.params.values())
    assert {n for n, decl in Music.params.items() if decl.ignored} == {"diffuse"}


@pytest.mark.parametrize("cls", LOCALIZERS)
def test_the_groups_reach_the_block_as_objects(cls):
    block = cls(count=2, f_high=6000, source_distance=1.6, search="exhaustive")
    assert block.detection == Detection(count=2) and block.band == Band(f_high=6000.0)
    assert block.near_field == NearField(source_distance=1.6) and block.grid.exhaustive


@pytest.mark.parametrize("name", ["cube8", "manyears_robot8"])
@pytest.mark.parametrize("distance", [None, 1.6])
def test_the_search_grid_delays_are_those_of_the_one_propagation_model(name, distance):
    arr = MicArray.from_param(name)
    near = NearField(source_distance=distance)
    tables = sp.make_tables(arr.positions, 48000, 1024, Band(), SearchGrid(level=2, coarse_level=1), near)
    points = sp.hierarchy(2, 1).fine.points
    d = path_lengths(points, arr.positions, near) / SPEED_OF_SOUND       # (G, M) seconds
    want = d[:, tables.pairs[:, 0]] - d[:, tables.pairs[:, 1]]            # arrival at i minus arrival at j
    lags = tables.fine_index % tables.lags + tables.fine_frac             # the tables' delays, in lag steps
    got = tables.lag0 + tables.lag_step * lags
    np.testing.assert_allclose(got, want, atol=tables.lag_step * 1e-4)
