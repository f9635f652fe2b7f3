"""Live tuning of the trackers: a change reaches the multi-source logic at the next batch, the tracks carry on."""

from __future__ import annotations

import math

import numpy as np
import pytest
from track_scenes import FRAME_DT

from flowears.block import ParamProblems, StreamMeta
from flowears.blocks.track import Kalman, ParticleFilter
from flowears.blocks.track import synthetic as sy
from flowears.testing import run_block

META = StreamMeta(sample_rate=48000, hop=512, frame_length=1024)
BLOCKS = [pytest.param(Kalman, id="kalman"), pytest.param(ParticleFilter, id="particle")]


def _started(cls, **params):
    """A tracking block started as a graph would start it (one frame processed)."""
    block = cls(new_threshold=0.1, **params)
    run_block(block, {"potentials": np.zeros((1, 4, 5), np.float32)}, META)
    return block


@pytest.mark.parametrize("cls", BLOCKS)
def test_a_tuned_value_reaches_the_core_and_the_tracks_carry_on(cls):
    pot = sy.potentials_stream(sy.static(30.0, int(2.0 / FRAME_DT), 10.0)[None], seed=41)
    block = _started(cls)
    first = block.process(potentials=pot[:100])["tracks"]
    ids_before = set(first[-1, :, 0].astype(int)) - {-1}
    assert ids_before
    changed = block.tune({"delete_time": 0.8, "delete_time_max": 2.0, "p_false": 0.1, "revive": False})
    assert changed == {"delete_time": 0.8, "delete_time_max": 2.0, "p_false": 0.1, "revive": False}
    core = block._core
    assert core.delete_frames == math.ceil(0.8 / FRAME_DT) and core.revive_frames == 0
    assert core._log_false == pytest.approx(math.log(0.1) - math.log(4 * math.pi))
    later = block.process(potentials=pot[100:])["tracks"]
    assert ids_before <= set(later[-1, :, 0].astype(int))      # same ids after the change


@pytest.mark.parametrize("cls", BLOCKS)
def test_a_bad_tuning_is_refused_with_the_graph_files_message(cls):
    block = _started(cls)
    before = block._core.delete_frames_max
    with pytest.raises(ParamProblems) as exc:
        block.tune({"delete_time_max": 0.1})          # below delete_time: the group's check
    assert "delete_time_max" in str(exc.value) and "must be >= delete_time" in str(exc.value)
    with pytest.raises(ParamProblems, match="not tunable while running"):
        block.tune({"slots": 4})                       # sizes the output
    assert block.delete_time_max == 1.5 and block._core.delete_frames_max == before      # nothing changed


def test_the_tracker_declares_its_tunable_parameters():
    names = set(Kalman.tunable_params())
    assert {"new_threshold", "confirm_time", "delete_time", "p_false", "p_new", "p_active_active", "p0",
            "revive", "merge", "handover_separation"} <= names
    assert "slots" not in names and "motion" not in names
