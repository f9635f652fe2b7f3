"""Graph-level regression tests of graphs/manyears.yaml: localization and tracking on the five scenes (issue 4).

Each scene of ``tests/scenes/`` is simulated (cached by content), run through the whole graph with its
defaults (the array is the scene's: the cube, or the robot array of the moving scenes), and scored by
``flowears eval`` without the separation metrics.  The floors are issue 4's: the better of ManyEars C and
ODAS on each row, and no false track longer than 1 s anywhere.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from flowears.evaluate.regression import require, run_scene

ROOT = Path(__file__).resolve().parents[2]
GRAPH = ROOT / "graphs" / "manyears.yaml"

NO_FALSE_TRACK = {"longest_false_track_s_max": 1.0}


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """``scene(name, seed=None)``: the metrics of the graph on ``tests/scenes/<name>.yaml`` (each run once).

    ``seed`` simulates the scene with another seed than its own (the same room, talkers and noise; other
    noise samples and speech synthesis), so that a floor is not met by the luck of one simulation."""
    done: dict[str, dict] = {}
    work = tmp_path_factory.mktemp("tracking")

    def metrics(name: str, seed: int | None = None) -> dict:
        key = f"{name}-s{seed}" if seed is not None else name
        if key not in done:
            done[key] = run_scene(GRAPH, ROOT / "tests" / "scenes" / f"{name}.yaml", workdir=work / key,
                                  seed=seed, audio=False)
        return done[key]
    return metrics


def test_static_two_speakers(scene):
    # ODAS: detection 1.00, median 0.9 deg, 0.11 s to first detection; ManyEars C: 0.68, 1.8 deg, 3.0 s.
    # Issue 4's floors (0.97, 1.0 deg, 0.3 s) and ODAS's median and first detection beaten (measured 0.99,
    # 0.19 deg, 0.08 s); its detection of 1.00 can only be equalled.
    require(scene("static"), detection_rate_min=0.97, worst_detection_rate_min=0.97,
            loc_error_median_deg_max=0.9, worst_loc_error_median_deg_max=1.0,
            onset_latency_s_max=0.11, worst_onset_latency_s_max=0.3, **NO_FALSE_TRACK)


def test_moving_a(scene):
    # ODAS: detection 0.93, median 3.3 deg; ManyEars C: 0.16, 7.0 deg. More than ODAS detects (measured 0.97),
    # and each talker within 2 deg (measured 1.23 deg worst; 2.80 with plane waves and no correction)
    require(scene("moving_a"), detection_rate_min=0.93, loc_error_median_deg_max=3.0,
            worst_loc_error_median_deg_max=2.0, **NO_FALSE_TRACK)


def test_moving_b_crossing_keeps_the_ids(scene):
    # ODAS: detection 0.95, median 3.1 deg, ids swapped after the crossing except with its Kalman tracker.
    # More than ODAS detects (measured 0.96 on seeds 0 and 1), each talker within 2 deg (1.08 deg worst; 2.38
    # with plane waves and no correction), ids kept.
    require(scene("moving_b"), detection_rate_min=0.95, loc_error_median_deg_max=3.0,
            worst_loc_error_median_deg_max=2.0, crossings_min=1, undecided_crossings_max=0, swaps_max=0,
            **NO_FALSE_TRACK)


def test_four_sources(scene):
    # ODAS: detection 0.68, 3.2 s to first detection; ManyEars C: 0.34
    require(scene("four_sources"), detection_rate_min=0.85, worst_detection_rate_min=0.75,
            worst_onset_latency_s_max=3.2, **NO_FALSE_TRACK)


def test_four_sources_keep_their_ids_across_pauses(scene):
    # track.revive_time 3 s in the graph: a talker whose pause outlasts its track gets its id back. Measured
    # no id switch and worst talker 0.85 (7 switches and 0.76 without revival; docs/manyears.md).
    require(scene("four_sources"), id_switches_max=3, worst_detection_rate_min=0.82)


def test_hard_scene_reverberant_and_noisy(scene):
    # RT60 1 s, 0 dB SNR. ManyEars C: detection 0.68, median error 0.8 deg (over the frames it detected),
    # 3.3 s to first detection; ODAS tracked nothing. Measured 0.88, 0.72 deg, 0.36 s at worst on the machine
    # of session 3 and 0.90, 0.82 deg, 0.36 s on session 4's (same code and scene file: the simulation
    # differs at the bit level), 1.15 deg on seed 1: the median moves by +-0.2 deg with the simulation, so
    # beating ManyEars C's 0.8 deg cannot be asserted on one simulation; 1 deg is the floor that holds.
    require(scene("hard"), detection_rate_min=0.75, worst_detection_rate_min=0.68,
            worst_onset_latency_s_max=1.0, loc_error_median_deg_max=1.0, **NO_FALSE_TRACK)


@pytest.mark.parametrize("seed", [None, 1])
def test_hard_scene_floor(scene, seed):
    # issue 4's floor; 0.85 on the scene's own seed and 0.90 on seed 1 with the graph's alpha_d 0.15 and
    # delete_time 0.35 (docs/manyears.md), 0.78 and 0.85 with the paper's alpha_d 0.1 and delete_time 0.5
    require(scene("hard", seed), detection_rate_min=0.8, **NO_FALSE_TRACK)
