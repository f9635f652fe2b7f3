"""The trackers give the tracks they gave before their speed-up (golden file made by the earlier code).

The golden holds the output of ``track.ParticleFilter`` (500 particles, seed 0) and ``track.Kalman``
on a synthetic stream where one source stops (its track is deleted), another starts later and moves,
and a localizer pads rows with NaN, with the defaults of then (``new_threshold`` 0.1, the cube demo's, now
set here; the default is the paper's 0.5).  On the machine that made it the outputs are bit-identical; the
tolerances only leave room for other CPUs' rounding of exp and log (ids must match exactly).
"""

from pathlib import Path

import numpy as np
import pytest
from track_scenes import CUBE_DEMO

from flowears.block import StreamMeta
from flowears.blocks.track import Kalman, ParticleFilter
from flowears.blocks.track import synthetic as sy
from flowears.testing import run_block

GOLDEN = Path(__file__).parent / "golden" / "tracks_before_speedup.npz"
META = StreamMeta(sample_rate=48000, hop=512, frame_length=1024)


def stream() -> np.ndarray:
    frames = 600
    a = sy.static(40.0, frames, 10.0, stop=250)
    b = sy.moving(-80.0, 20.0, frames, -5.0)
    b[:100] = np.nan
    pot = sy.potentials_stream(np.stack([a, b]), q=4, seed=11)
    pot[::9, 3, :] = np.nan
    return pot


@pytest.mark.parametrize("cls, atol", [(ParticleFilter, 1e-4), (Kalman, 1e-7)], ids=["ParticleFilter", "Kalman"])
def test_tracks_match_the_earlier_code(cls, atol):
    got = run_block(cls(**CUBE_DEMO), {"potentials": stream()}, META, batch=64, seed=0)["tracks"]
    with np.load(GOLDEN) as ref:
        want = ref[cls.__name__]
    np.testing.assert_array_equal(got[:, :, 0], want[:, :, 0])
    np.testing.assert_allclose(got[:, :, 1:], want[:, :, 1:], rtol=0, atol=atol)
    assert len(set(want[:, :, 0].ravel()) - {-1.0}) == 2      # both sources were tracked
