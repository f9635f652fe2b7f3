"""Merge: two tracks on one talker become one; two talkers crossing stay two (``merge``)."""

from __future__ import annotations

import numpy as np
import pytest
from track_scenes import FRAME_DT, all_ids, lifecycle, majority, matched_ids, run

from flowears.blocks.track import synthetic as sy
from flowears.blocks.track.groups import Merge
from flowears.blocks.track.kalman import make_kalman_tracker
from flowears.blocks.track.particle_filter import make_particle_tracker


def particle(**options):
    return make_particle_tracker(rng=np.random.default_rng(5), lifecycle=lifecycle(), **options)


def kalman(**options):
    return make_kalman_tracker(lifecycle=lifecycle(), **options)


def kalman_imm(**options):
    return make_kalman_tracker(still=(0.5, 0.005), lifecycle=lifecycle(), **options)


TRACKERS = [pytest.param(particle, id="particle"), pytest.param(kalman, id="kalman"),
            pytest.param(kalman_imm, id="kalman-imm")]


def _duplicate_stream(seed: int = 31) -> tuple[np.ndarray, np.ndarray]:
    """One still talker at 30 deg, and for its first 1.5 s a second run of potentials that starts 16 deg
    away and closes in on it (an early reflection the localizer pulls onto the direct path), then stays
    on the talker: two tracks end up on one talker.  Truth ``(T, 3)`` and potentials."""
    frames = int(5.0 / FRAME_DT)
    talker = sy.static(30.0, frames, 10.0)
    approach = int(1.5 / FRAME_DT)
    double = np.concatenate([sy.moving(46.0, 30.5, approach, 10.0), sy.static(30.5, frames - approach, 10.0)])
    return talker, sy.potentials_stream(np.stack([talker, double]), seed=seed)


@pytest.mark.parametrize("make", TRACKERS)
def test_two_tracks_on_one_talker_merge_into_one(make):
    talker, pot = _duplicate_stream()
    late = int(3.5 / FRAME_DT)
    for merge in (False, True):
        out = run(make(merge=Merge(merge=merge)), pot)
        on = out[late:, :, 0] >= 0
        per_frame = on.sum(axis=1)
        if merge:
            # one track left on the talker for the last 1.5 s, and it is the first one (more evidence)
            assert per_frame.max() == 1, per_frame.max()
            first = majority(matched_ids(out, talker)[:int(0.5 / FRAME_DT)])
            assert set(out[late:, :, 0][on].astype(int)) == {first}
        else:
            assert np.mean(per_frame == 2) > 0.5, "without merging both tracks stay"


@pytest.mark.parametrize("make", TRACKERS)
def test_two_talkers_crossing_are_not_merged(make):
    # two talkers walk through each other's direction at 30 deg/s: at the crossing their directions are equal,
    # their velocities opposite, so the states differ and both ids are kept
    frames = int(4.0 / FRAME_DT)
    a = sy.moving(-60.0, 60.0, frames, 10.0)
    b = sy.moving(60.0, -60.0, frames, 10.0)
    out = run(make(), sy.potentials_stream(np.stack([a, b]), seed=33))
    half = frames // 2
    for truth in (a, b):
        ids = matched_ids(out, truth)
        before, after = majority(ids[:half - 40]), majority(ids[half + 40:])
        assert before >= 1 and before == after, (before, after)
    assert len(all_ids(out)) == 2
