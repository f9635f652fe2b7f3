"""Revival: a talker whose pause outlasts its track's allowance gets its id back where its track predicts it."""

from __future__ import annotations

import numpy as np
import pytest
from track_scenes import FRAME_DT, all_ids, lifecycle, majority, matched_ids, run, track_error

from flowears.blocks.track import synthetic as sy
from flowears.blocks.track.groups import Handover, Revival
from flowears.blocks.track.kalman import make_kalman_tracker
from flowears.blocks.track.particle_filter import make_particle_tracker
from flowears.blocks.track.tracker import TrackerCore


def particle(**options):
    options.setdefault("lifecycle", lifecycle())
    return make_particle_tracker(rng=np.random.default_rng(7), **options)


def kalman(**options):
    options.setdefault("lifecycle", lifecycle())
    return make_kalman_tracker(**options)


def kalman_imm(**options):
    options.setdefault("lifecycle", lifecycle())
    return make_kalman_tracker(still=(0.5, 0.005), **options)


TRACKERS = [pytest.param(particle, id="particle"), pytest.param(kalman, id="kalman"),
            pytest.param(kalman_imm, id="kalman-imm")]


def _talk_pause_talk(pause_s: float, azimuth: float = 30.0, seed: int = 21) -> tuple[np.ndarray, np.ndarray]:
    """One still talker: 2 s, a pause of ``pause_s``, 1 s again; truth ``(T, 3)`` and potentials."""
    talk, pause, again = int(2.0 / FRAME_DT), int(pause_s / FRAME_DT), int(1.0 / FRAME_DT)
    truth = sy.static(azimuth, talk + pause + again, 10.0)
    truth[talk:talk + pause] = np.nan
    return truth, sy.potentials_stream(truth[None], seed=seed)


def _ids_before_after(out: np.ndarray, truth: np.ndarray) -> tuple[int, int]:
    ids = matched_ids(out, truth)
    talk = int(2.0 / FRAME_DT)
    return majority(ids[:talk]), majority(ids[-int(0.5 / FRAME_DT):])


@pytest.mark.parametrize("make", TRACKERS)
def test_a_talker_back_after_a_long_pause_gets_its_id_back(make):
    # the pause (2.5 s) outlasts the longest allowance (delete_time_max 1.5 s), so the track is deleted
    truth, pot = _talk_pause_talk(2.5)
    back = int(4.5 / FRAME_DT)
    onset = {}
    for revive in (False, True):
        out = run(make(revival=Revival(revive=revive)), pot)
        before, after = _ids_before_after(out, truth)
        assert before >= 1 and after >= 1
        assert (before == after) == revive, (revive, before, after)
        onset[revive] = int(np.flatnonzero(matched_ids(out, truth)[back:] >= 0)[0])
        # deleted while away: no track on the output in the middle of the pause
        middle = int((2.0 + 1.6) / FRAME_DT)
        assert not (out[middle:middle + 20, :, 0] >= 0).any()
    # a revived track is on the output at once; a new one after its confirmation
    assert onset[True] < onset[False] and onset[True] <= 3, onset


@pytest.mark.parametrize("make", TRACKERS)
def test_no_revival_after_revive_time_or_far_from_the_prediction(make):
    truth, pot = _talk_pause_talk(2.5)
    out = run(make(revival=Revival(revive_time=0.5)), pot)        # the track was gone for > 0.5 s
    before, after = _ids_before_after(out, truth)
    assert before != after
    # a talker comes back 140 degrees away, beyond where the deleted track's prediction reaches: a new id
    # (the Kalman prediction stays within tens of degrees after 3 s; the particle filter's excitation state
    # spreads its cloud wider)
    talk = int(2.0 / FRAME_DT)
    moved = truth.copy()
    moved[talk:] = sy.static(170.0, len(truth) - talk, 10.0)
    moved[talk:talk + int(2.5 / FRAME_DT)] = np.nan
    out = run(make(), sy.potentials_stream(moved[None], seed=21))
    before, after = _ids_before_after(out, moved)
    assert before >= 1 and after >= 1 and before != after


@pytest.mark.parametrize("make", TRACKERS[1:])
def test_a_walker_keeps_its_id_through_a_pause_where_its_track_predicts_it(make):
    # a talker walks at 20 deg/s, pauses 1.5 s while walking on, and speaks again 30 deg further: the
    # deleted track's prediction (moving on, its uncertainty grown) covers where it is heard again; the same
    # talker back at the place it fell silent would be far from that prediction
    talk, pause, again = int(2.0 / FRAME_DT), int(1.5 / FRAME_DT), int(1.0 / FRAME_DT)
    frames = talk + pause + again
    walker = sy.moving(0.0, 20.0 * frames * FRAME_DT, frames, 5.0)
    walker[talk:talk + pause] = np.nan
    out = run(make(lifecycle=lifecycle(delete_time=0.2, delete_time_max=0.3)), sy.potentials_stream(walker[None],
                                                                                                      seed=29))
    before, after = _ids_before_after(out, walker)
    assert before >= 1 and before == after
    assert len(all_ids(out)) == 1


@pytest.mark.parametrize("make", TRACKERS[1:])
def test_a_revived_track_starts_from_its_old_estimate(make):
    # the old Kalman filter (2 s of averaging) is closer to the talker at the first frames back than a new
    # one (a particle filter's cloud spreads over the pause: revival gives it back its id only)
    # (compared from 0.1 s after the return, when the new track is confirmed too: a revival is confirmed at once)
    truth, pot = _talk_pause_talk(2.5, seed=23)
    back = int(4.6 / FRAME_DT)
    errors = {}
    for revive in (False, True):
        out = run(make(revival=Revival(revive=revive)), pot)
        _, after = _ids_before_after(out, truth)
        err = track_error(out, truth, after)[back:back + int(0.3 / FRAME_DT)]
        errors[revive] = float(np.nanmean(err))
    assert errors[True] < errors[False], errors


def test_two_talkers_each_get_their_own_id_back():
    talk, pause, again = int(2.0 / FRAME_DT), int(2.5 / FRAME_DT), int(1.0 / FRAME_DT)
    a = sy.static(30.0, talk + pause + again, 10.0)
    b = sy.static(-60.0, talk + pause + again, 0.0)
    a[talk:talk + pause] = np.nan
    b[talk:talk + pause] = np.nan
    pot = sy.potentials_stream(np.stack([a, b]), seed=25)
    out = run(kalman_imm(), pot)
    for truth in (a, b):
        before, after = _ids_before_after(out, truth)
        assert before >= 1 and before == after
    assert len(all_ids(out)) <= 3


class _PlainBank:
    """A user's filter bank without the revival methods: revival is off, the tracker still runs."""

    def __init__(self):
        self.inner = make_kalman_tracker().bank

    def __getattr__(self, name):
        if name in ("snapshot", "advance", "log_density", "restore"):
            raise AttributeError(name)
        return getattr(self.inner, name)


def test_a_bank_without_snapshots_never_revives():
    truth, pot = _talk_pause_talk(2.5)
    core = TrackerCore(_PlainBank(), FRAME_DT, lifecycle=lifecycle(), revival=Revival())
    assert core.revive_frames == 0
    before, after = _ids_before_after(run(core, pot), truth)
    assert before >= 1 and after >= 1 and before != after


@pytest.mark.parametrize("make", TRACKERS)
def test_a_quiet_track_is_handed_over_to_a_new_one_nearby(make):
    # a talker speaks 2 s at 30 deg, walks silently to 50 deg in 0.6 s and speaks there. A Kalman track cannot
    # follow a silent walker and would wait at 30 deg for its allowance (up to 1.5 s); with
    # handover_separation 25 deg it goes as soon as the new track is confirmed. (A particle filter's cloud
    # spreads and may catch up with the talker instead.) A silent talker 60 deg away keeps its track.
    talk, walk, again = int(2.0 / FRAME_DT), int(0.6 / FRAME_DT), int(1.5 / FRAME_DT)
    frames = talk + walk + again
    walker = np.concatenate([sy.static(30.0, talk, 10.0), sy.moving(30.0, 50.0, walk, 10.0),
                             sy.static(50.0, again, 10.0)])
    walker[talk:talk + walk] = np.nan
    neighbour = sy.static(-30.0, frames, 10.0)
    neighbour[talk:] = np.nan
    pot = sy.potentials_stream(np.stack([walker, neighbour]), seed=27)
    back = talk + walk
    late = back + int(0.25 / FRAME_DT)
    where_it_was = sy.static(30.0, 1, 10.0)[0]
    for separation in (0.0, 25.0):
        out = run(make(handover=Handover(handover_separation=separation)), pot)
        rows = out[late:]
        on = rows[..., 0] >= 0
        lingering = on & (sy.angle_deg(rows[..., 1:4], where_it_was) < 8.0)
        if separation:
            assert not lingering.any(), "a track stays where the talker was"
        elif make is not particle:
            assert lingering.any(), "without hand-over the old track waits"
        near = majority(matched_ids(out, neighbour)[:talk])
        assert (out[back + 10:back + 30, :, 0] == near).any(), "the silent neighbour's track stays"


def test_deleted_tracks_remembered_are_at_most_the_slot_count():
    # 12 talkers, one after the other, each speaking 0.6 s at its own place: every track is deleted in turn;
    # with 4 slots the tracker remembers the 4 most recent
    frames_each = int(0.6 / FRAME_DT)
    rows = []
    for k in range(12):
        truth = np.full((12 * frames_each, 3), np.nan)
        truth[k * frames_each:(k + 1) * frames_each] = sy.static(30.0 * k, frames_each, 10.0)
        rows.append(truth)
    pot = sy.potentials_stream(np.stack(rows), seed=43)
    core = make_kalman_tracker(lifecycle=lifecycle(slots=4, delete_time=0.2, delete_time_max=0.2))
    counts = []
    for frame in pot:
        core.step(frame)
        counts.append(len(core.ghosts))
    assert max(counts) == 4 and counts[-1] <= 4


@pytest.mark.parametrize("make", TRACKERS)
@pytest.mark.parametrize("seed", [21, 3])
def test_a_track_pulled_away_while_quiet_is_remembered_where_its_talker_was(make, seed):
    # In the first 0.6 s of the pause a weak peak (a later potential: a reflection, noise) drifts from the
    # talker to 40 degrees away; the quiet track follows it before it is deleted. It is remembered as it was when
    # its evidence stopped, so the talker heard again where it was gets its id back (before: a new id, for both
    # Kalman filters).
    truth, pot = _talk_pause_talk(2.5, seed=seed)
    talk, drift = int(2.0 / FRAME_DT), int(0.6 / FRAME_DT)
    for i in range(drift):
        pot[talk + i, 1, :3] = sy.direction(30.0 + 40.0 * (i + 1) / drift, 10.0)
    before, after = _ids_before_after(run(make(), pot), truth)
    assert before >= 1 and before == after, (before, after)
