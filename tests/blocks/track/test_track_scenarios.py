"""Both trackers on synthetic potential streams with known trajectories (tracks, ids, lifecycle)."""

import math
import time

import numpy as np
import pytest
from track_scenes import FRAME_DT, all_ids, lifecycle, majority, matched_ids, run, track_error

from flowears.blocks.track import synthetic as sy
from flowears.blocks.track.groups import Revival
from flowears.blocks.track.kalman import make_kalman_tracker
from flowears.blocks.track.particle_filter import make_particle_tracker


def particle(**options):
    options.setdefault("lifecycle", lifecycle())
    return make_particle_tracker(rng=np.random.default_rng(7), **options)


def kalman(**options):
    options.setdefault("lifecycle", lifecycle())
    return make_kalman_tracker(**options)


TRACKERS = [pytest.param(particle, id="particle"), pytest.param(kalman, id="kalman")]


@pytest.mark.parametrize("make", TRACKERS)
def test_static_source_tracked_within_two_degrees(make):
    frames, onset = 300, 10
    truth = sy.static(40.0, frames, 15.0, start=onset)
    out = run(make(), sy.potentials_stream(truth[None], seed=11))
    ids = matched_ids(out, truth, 5.0)
    first = int(np.flatnonzero(ids >= 0)[0])
    assert (first - onset) * FRAME_DT <= 0.3                    # first detection
    assert all_ids(out) == {1}                                  # one id, nothing else confirmed
    settled = onset + int(0.5 / FRAME_DT)
    err = track_error(out, truth, 1)[settled:]
    assert np.all(np.isfinite(err))                             # never lost
    assert np.median(err) < 1.0 and np.percentile(err, 90) < 2.5 and err.max() < 4.0   # noise: 2 deg
    assert np.all(out[:onset, :, 0] == -1)


@pytest.mark.parametrize("make", TRACKERS)
def test_two_static_sources_each_keep_one_id(make):
    frames = 400
    a, b = sy.static(0.0, frames), sy.static(90.0, frames, 10.0)
    out = run(make(), sy.potentials_stream(np.stack([a, b]), seed=12))
    ids_a, ids_b = matched_ids(out, a), matched_ids(out, b)
    settled = int(0.5 / FRAME_DT)
    assert set(ids_a[settled:]) == {majority(ids_a)}
    assert set(ids_b[settled:]) == {majority(ids_b)}
    assert majority(ids_a) != majority(ids_b)
    assert all_ids(out) == {1, 2}


@pytest.mark.parametrize("make", TRACKERS)
@pytest.mark.parametrize("seed", [0, 1])
def test_crossing_sources_keep_their_ids(make, seed):
    # 180 degrees apart, each moving to the other's place at 45 deg/s, meeting half way
    frames = int(4.0 / FRAME_DT)
    a, b = sy.moving(-90.0, 90.0, frames), sy.moving(90.0, -90.0, frames)
    out = run(make(), sy.potentials_stream(np.stack([a, b]), seed=seed))
    ids_a, ids_b = matched_ids(out, a), matched_ids(out, b)
    early, late = slice(int(0.1 * frames), int(0.4 * frames)), slice(int(0.6 * frames), frames)
    assert majority(ids_a[early]) == majority(ids_a[late]) >= 1
    assert majority(ids_b[early]) == majority(ids_b[late]) >= 1
    assert majority(ids_a[early]) != majority(ids_b[early])
    assert np.mean(ids_a[late] == majority(ids_a[early])) > 0.9


@pytest.mark.parametrize("make", TRACKERS)
def test_source_that_stops_is_deleted_after_the_configured_time(make):
    frames, stop, delete_time = 450, 150, 1.0
    a, b = sy.static(0.0, frames, stop=stop), sy.static(100.0, frames, 20.0)
    out = run(make(lifecycle=lifecycle(delete_time=delete_time, delete_time_max=delete_time)),
              sy.potentials_stream(np.stack([a, b]), seed=13))
    id_a = majority(matched_ids(out, a)[:stop])
    id_b = majority(matched_ids(out, b))
    present = (out[:, :, 0] == id_a).any(axis=1)
    gone = int(np.flatnonzero(present)[-1]) + 1
    # counted from the track's last frame of evidence, a few frames before the source stops at most
    assert delete_time - 0.05 <= (gone - stop) * FRAME_DT <= delete_time + 0.1
    assert not present[gone:].any()
    assert (out[int(0.5 / FRAME_DT):, :, 0] == id_b).any(axis=1).all()   # the other one stays
    # its activity (eq 21) fell once it went silent; a false alarm nearby lifts it for a frame
    rows = out[stop + 20:gone][out[stop + 20:gone, :, 0] == id_a]
    assert np.median(rows[:, 4]) < 0.1 and np.mean(rows[:, 4]) < 0.15


@pytest.mark.parametrize("make", TRACKERS)
def test_false_alarms_alone_confirm_no_track(make):
    frames = 600
    silent = np.full((1, frames, 3), np.nan)
    # noise energy up to 1.3 E_T: some first peaks are likely enough to start a tentative track
    pot = sy.potentials_stream(silent, seed=14, noise_energy=(0.2, 1.3))
    tracker = make()
    tentative = 0
    for frame in pot:
        out = tracker.step(frame)
        assert np.all(out[:, 0] == -1)
        tentative = max(tentative, tracker.bank.n)
    assert tentative >= 1                                        # creation was exercised
    assert tracker.next_id == 1


@pytest.mark.parametrize("make,options", [
    pytest.param(particle, {}, id="particle"),
    pytest.param(kalman, {"observation_std": math.radians(0.5)}, id="kalman-narrow"),
])
def test_strong_source_is_not_lost_when_a_weaker_one_appears(make, options):
    # the ODAS failure: products of narrow likelihoods underflow and the strong track is dropped
    frames, onset = 400, 100
    a, b = sy.static(20.0, frames), sy.static(80.0, frames, start=onset)
    pot = sy.potentials_stream(np.stack([a, b]), seed=15, levels=[10.0, 1.0], noise_deg=1.0,
                               source_energy=(5.0, 10.0))
    out = run(make(**options), pot)
    ids_a = matched_ids(out, a, 5.0)
    settled = int(0.3 / FRAME_DT)
    assert set(ids_a[settled:]) == {1}
    assert np.nanmax(track_error(out, a, 1)[settled:]) < 3.0
    ids_b = matched_ids(out, b, 5.0)
    assert (ids_b[onset + int(1.0 / FRAME_DT):] == 2).all()      # and the weaker one is tracked too


@pytest.mark.parametrize("make", TRACKERS)
def test_twelve_potentials_and_eight_sources(make):
    frames = 150
    sources = np.stack([sy.static(45.0 * i, frames, 10.0 * (i % 3)) for i in range(8)])
    pot = sy.potentials_stream(sources, q=12, seed=16)
    tracker = make()
    t0 = time.perf_counter()
    out = run(tracker, pot)
    per_frame = (time.perf_counter() - t0) / frames
    assert per_frame < 0.03                   # ODAS: 14 ms a frame at Q = 8, crashed at Q = 12
    final = out[-1]
    assert int((final[:, 0] >= 0).sum()) == 8
    for s in range(8):
        assert matched_ids(out[-1:], sources[s, -1:])[0] >= 1


def _pause_stream(talk_s: float, pause_s: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """One source that talks ``talk_s``, pauses ``pause_s`` and talks again, as potentials."""
    talk, pause = int(talk_s / FRAME_DT), int(pause_s / FRAME_DT)
    frames = talk + pause + int(0.5 / FRAME_DT)
    truth = sy.static(30.0, frames)
    truth[talk:talk + pause] = np.nan
    return truth, sy.potentials_stream(truth[None], seed=seed)


@pytest.mark.parametrize("make", TRACKERS)
def test_an_established_track_outlives_a_pause_that_deletes_a_young_one(make):
    # delete_time 0.5 s for a new track, growing to delete_time_max 1.0 s with 1 s of evidence
    for talk, kept in ((0.3, False), (2.0, True)):
        truth, pot = _pause_stream(talk, 0.8, seed=17)
        out = run(make(revival=Revival(revive=False)), pot)    # the allowance alone, without revival
        ids = matched_ids(out, truth)
        before = majority(ids[:int(talk / FRAME_DT)])
        after = majority(ids[-int(0.3 / FRAME_DT):])
        assert before >= 1 and after >= 1
        assert (before == after) == kept, (talk, before, after)


@pytest.mark.parametrize("make", TRACKERS)
def test_low_probability_potentials_alone_do_not_keep_a_track(make):
    # after 1 s the source only ever comes out as the third potential of a frame (eq 6: P = 0.16), like a
    # reflection or a side lobe: no evidence, so the track goes after delete_time_max (1 s)
    frames, stop = int(3.0 / FRAME_DT), int(1.0 / FRAME_DT)
    truth = sy.static(-50.0, frames)
    pot = sy.potentials_stream(truth[None], seed=18)
    late = pot[stop:]
    late[:, [0, 2]] = late[:, [2, 0]]                        # the source's row becomes q = 2
    late[:, 0, 3:] = [0.1, sy.eq6_probability(0.1)]          # a weak first peak elsewhere
    late[:, 2, 3:] = [0.0, 0.16]
    out = run(make(lifecycle=lifecycle(delete_time_max=1.0, moving_speed=None)), pot)
    alive = np.flatnonzero((out[:, :, 0] == 1).any(axis=1))
    assert 0.9 <= (alive[-1] + 1 - stop) * FRAME_DT <= 1.15


@pytest.mark.parametrize("make", TRACKERS)
def test_a_moving_track_that_loses_its_source_goes_sooner_than_a_still_one(make):
    # both talk 2 s then fall silent; the one walking at 40 deg/s (faster than moving_speed, 25 deg/s) will
    # not be where its track is when it speaks again: its track goes after delete_time (0.5 s), the still
    # one's up to delete_time_max (1.5 s; less the share its estimated speed, a few deg/s of noise, takes)
    frames, stop = int(3.5 / FRAME_DT), int(2.0 / FRAME_DT)
    still = sy.static(100.0, frames, 10.0, stop=stop)
    walking = sy.moving(-80.0, -80.0 + 40.0 * frames * FRAME_DT, frames)
    walking[stop:] = np.nan
    out = run(make(), sy.potentials_stream(np.stack([still, walking]), seed=19))
    gone = {}
    for name, truth in (("still", still), ("walking", walking)):
        tid = majority(matched_ids(out, truth)[:stop])
        alive = np.flatnonzero((out[:, :, 0] == tid).any(axis=1))
        gone[name] = (alive[-1] + 1 - stop) * FRAME_DT
    assert 0.4 <= gone["walking"] <= 0.75, gone
    assert 1.0 <= gone["still"] <= 1.6, gone
