"""The trackers' parameter groups (blocks/track/groups.py): shared by both blocks, checked together, handed as is."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from track_scenes import CUBE_DEMO

from flowears.api import check
from flowears.block import ParamProblems, StreamMeta
from flowears.blocks.track import Kalman, ParticleFilter
from flowears.blocks.track import synthetic as sy
from flowears.blocks.track.groups import Handover, Hypotheses, Lifecycle, Merge, Motion, Observability, Revival
from flowears.blocks.track.particle_filter import ParticleStates
from flowears.params import ParamError
from flowears.testing import run_block

ROOT = Path(__file__).resolve().parents[3]
GRAPH = ROOT / "graphs" / "manyears.yaml"
META = StreamMeta(sample_rate=48000, hop=512, frame_length=1024)
BLOCKS = [pytest.param(Kalman, id="Kalman"), pytest.param(ParticleFilter, id="ParticleFilter")]
SHARED = {"lifecycle": Lifecycle, "hypotheses": Hypotheses, "observability": Observability, "revival": Revival,
          "handover": Handover, "motion_model": Motion}


def graph_track_lines() -> dict:
    """The parameters ``graphs/manyears.yaml`` gives its ``track`` block (without ``type``)."""
    lines = dict(yaml.safe_load(GRAPH.read_text())["blocks"]["track"])
    assert lines.pop("type") == "track.Kalman"
    return lines


def test_both_trackers_use_the_same_groups():
    for cls in (Kalman, ParticleFilter):
        assert {name: uses.group for name, uses in cls.groups.items() if name in SHARED} == SHARED
        for group in SHARED.values():
            assert set(group.params) <= set(cls.params)
    # what the particle filter cannot use it says why; the Kalman filter uses every shared line
    ignored = {name: decl.ignored for name, decl in ParticleFilter.params.items() if decl.ignored}
    assert set(ignored) == {"motion", "still_motion", "model_switch_rate"} and all(ignored.values())
    assert not any(decl.ignored for decl in Kalman.params.values())
    assert "states" in ParticleFilter.groups and "states" not in Kalman.groups   # Table 1: the particles' own


@pytest.mark.parametrize("cls", BLOCKS)
def test_every_track_line_of_the_standard_graph_is_a_shared_group_line_both_accept(cls):
    lines = graph_track_lines()
    shared = {name for group in SHARED.values() for name in group.params}
    assert set(lines) <= shared, set(lines) - shared
    block = cls(**lines)
    assert block.lifecycle.delete_time == lines["delete_time"] and block.lifecycle.slots == lines["slots"]
    assert block.motion_model.still_motion == lines["still_motion"]


@pytest.mark.parametrize("cls", BLOCKS)
def test_the_standard_graph_checks_with_either_tracker(cls, tmp_path):
    text = GRAPH.read_text()
    swapped = tmp_path / "manyears.yaml"
    swapped.write_text(text.replace("{type: track.Kalman,", f"{{type: track.{cls.__name__},", 1))
    assert check(swapped) == []
    bad = tmp_path / "bad.yaml"
    bad.write_text(swapped.read_text().replace("delete_time_max: 0.5", "delete_time_max: 0.2", 1))
    problems = check(bad)
    assert [d.message for d in problems] == [
        f"block 'track' (track.{cls.__name__}): parameter 'delete_time_max' must be >= delete_time (0.35 s): the "
        f"allowance grows from delete_time to it; got 0.2 s"]
    line = next(i for i, row in enumerate(bad.read_text().splitlines(), 1) if "delete_time_max: 0.2" in row)
    assert problems[0].pos.line == line
    assert bad.read_text().splitlines()[line - 1][problems[0].pos.col - 1:].startswith("delete_time_max")


def test_the_particle_filter_ignores_what_it_says_it_ignores():
    pot = sy.potentials_stream(np.stack([sy.static(30.0, 200, 10.0), sy.moving(-60.0, 0.0, 200)]), seed=4)
    plain = run_block(ParticleFilter(particles=100, **CUBE_DEMO), {"potentials": pot}, META, seed=3)["tracks"]
    given = ParticleFilter(particles=100, motion=[0.1, 0.9], still_motion=[0.5, 0.005], model_switch_rate=1.0,
                           **CUBE_DEMO)
    np.testing.assert_array_equal(run_block(given, {"potentials": pot}, META, seed=3)["tracks"], plain)
    assert (plain[:, :, 0] >= 0).any()
    # while a line it uses does change the tracks
    wide = run_block(ParticleFilter(particles=100, spawn_spread=20.0, **CUBE_DEMO), {"potentials": pot}, META,
                     seed=3)["tracks"]
    assert not np.array_equal(wide, plain)


@pytest.mark.parametrize("cls", BLOCKS)
def test_the_core_gets_the_blocks_groups_as_they_are(cls):
    block = cls(revive_time=3.0, handover_separation=25.0, moving_speed=None, **CUBE_DEMO)
    run_block(block, {"potentials": np.zeros((1, 4, 5), np.float32)}, META)
    core = block._core
    assert core.lifecycle is block.lifecycle and core.hypotheses is block.hypotheses
    assert core.observability is block.observability and core.revival is block.revival
    assert core.handover is block.handover and core.merge is block.merging
    # degrees and seconds in the groups, radians and frames in the core
    assert core._cos_handover == math.cos(math.radians(25.0)) and core._moving_speed == math.inf
    assert core.revive_frames == math.ceil(3.0 * 48000 / 512) and core.slots == 8


# ------------------------------------------------------------------------------------------------- checks
def test_lifecycle_check():
    assert Lifecycle(confirm_time=0.5, probation_time=0.5, delete_time=1.0, delete_time_max=1.0).confirm_time == 0.5
    with pytest.raises(ParamError) as exc:
        Lifecycle(confirm_time=0.6)
    assert exc.value.problems == ["confirm_time must be <= probation_time (0.5 s), or no new track is confirmed "
                                  "before it is dropped; got 0.6 s"]
    with pytest.raises(ParamError) as exc:
        Lifecycle(delete_time=2.0)
    assert exc.value.problems == ["delete_time_max must be >= delete_time (2 s): the allowance grows from "
                                  "delete_time to it; got 1.5 s"]
    with pytest.raises(ParamProblems) as exc:    # on a block, at the parameter
        ParticleFilter(confirm_time=0.6, delete_time=2.0)
    assert [name for name, _ in exc.value.problems] == ["confirm_time", "delete_time_max"]


def test_hypotheses_check():
    assert Hypotheses(p_false=0.5, p_new=0.49).p_new == 0.49
    with pytest.raises(ParamError) as exc:
        Hypotheses(p_false=0.6, p_new=0.4)
    assert exc.value.problems == ["p_new plus p_false (0.6) must be below 1, leaving a prior for the tracked "
                                  "sources; got 0.4"]


def test_observability_check():
    assert Observability(p_b=0.15, p_m=0.85).p_m == 0.85       # the library's: a fully observed source is active
    with pytest.raises(ParamError) as exc:
        Observability(p_b=0.3)
    assert exc.value.problems == ["p_m plus p_b (0.3) must be at most 1: P_b + P_m P_s is the probability a fully "
                                  "observed source is active (eq 22); got 0.85"]


def test_motion_check():
    assert Motion(still_motion=[0.5, 0.005]).still_motion == [0.5, 0.005] and Motion().still_motion is None
    with pytest.raises(ParamError) as exc:
        Motion(motion=[0.5, 0.0], still_motion=[0.5, 0])
    assert exc.value.problems == ["motion item 1 (beta) must be > 0 1/s; got 0.0 1/s",
                                  "still_motion item 1 (beta) must be > 0 1/s; got 0.0 1/s"]


def test_particle_states_check():
    assert ParticleStates(state_ratios=[0, 1, 0]).state_ratios == [0.0, 1.0, 0.0]
    with pytest.raises(ParamError) as exc:
        ParticleStates(state_ratios=[0, 0, 0])
    assert exc.value.problems == ["state_ratios needs a positive sum, got [0.0, 0.0, 0.0]: no particle would have "
                                  "a motion state"]


def test_revival_and_handover_bounds():
    assert Revival().revive and Merge().merge                        # on: no knob beyond the switch
    assert Handover().handover_separation == 0.0                       # off unless a graph asks
    with pytest.raises(ParamError, match="revive_time must be > 0 s"):
        Revival(revive_time=0)
    with pytest.raises(ParamError, match="handover_separation must be <= 90 deg"):
        Handover(handover_separation=120)
