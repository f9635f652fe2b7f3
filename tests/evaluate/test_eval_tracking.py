"""The evaluator on hand-made tracks whose right answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from flowears.evaluate import evaluate
from flowears.evaluate.geometry import direction, great_circle_deg
from flowears.evaluate.synthetic import frame_times, write_tracks, write_truth

DT = 0.01  # truth period
FT = 512 / 48000  # run frame period


def run(tmp_path, sources, tracks, duration=10.0, **kw):
    truth = write_truth(tmp_path / "sim", duration, sources)
    write_tracks(tmp_path / "run", frame_times(duration), tracks)
    return evaluate(tmp_path / "run", truth, audio=False, **kw)


TWO = [{"name": "s1", "azimuth": 45.0}, {"name": "s2", "azimuth": -45.0, "elevation": 10.0}]


def test_perfect_tracks(tmp_path):
    m = run(tmp_path, TWO, [{"id": 1, "azimuth": 45.0}, {"id": 2, "azimuth": -45.0, "elevation": 10.0}])
    s = m["summary"]
    assert s["detection_rate"] == 1.0
    assert s["loc_error_p95_deg"] < 1e-6
    assert s["false_track_s"] == 0 and s["id_switches"] == 0 and s["swaps"] == 0 and s["crossings"] == 0
    assert m["sources"]["s1"]["track_id"] == 1 and m["sources"]["s2"]["track_id"] == 2
    assert m["sources"]["s1"]["onset_latency_s"] == 0.0
    assert s["tracks"] == 2


def test_constant_offset_of_5_degrees(tmp_path):
    m = run(tmp_path, TWO, [{"id": 1, "azimuth": 50.0}, {"id": 2, "azimuth": -45.0, "elevation": 15.0}])
    for name in ("s1", "s2"):
        v = m["sources"][name]
        assert v["detection_rate"] == 1.0
        for k in ("loc_error_mean_deg", "loc_error_median_deg", "loc_error_p95_deg"):
            assert v[k] == pytest.approx(5.0, abs=1e-6)
    assert m["sources"]["s1"]["azimuth_bias_deg"] == pytest.approx(5.0, abs=1e-6)
    assert m["sources"]["s1"]["elevation_bias_deg"] == pytest.approx(0.0, abs=1e-6)
    assert m["sources"]["s2"]["elevation_bias_deg"] == pytest.approx(5.0, abs=1e-6)
    assert m["summary"]["false_track_s"] == 0


def test_offset_beyond_gate_is_a_miss_and_a_false_track(tmp_path):
    m = run(tmp_path, TWO[:1], [{"id": 1, "azimuth": 57.0}], duration=4.0)
    assert m["summary"]["detection_rate"] == 0.0
    assert m["sources"]["s1"]["onset_latency_s"] is None
    assert m["summary"]["worst_onset_latency_s"] == float("inf")
    assert m["summary"]["false_track_s"] == pytest.approx(4.0, abs=DT)
    # a wider gate accepts it
    m = evaluate(tmp_path / "run", tmp_path / "sim" / "truth.json", audio=False, gate_deg=15)
    assert m["summary"]["detection_rate"] == 1.0
    assert m["summary"]["loc_error_median_deg"] == pytest.approx(12.0, abs=1e-6)


def test_id_switch(tmp_path):
    ids = lambda t: np.where(t < 4.0, 1, 7)  # noqa: E731
    m = run(tmp_path, TWO, [{"id": ids, "azimuth": 45.0}, {"id": 2, "azimuth": -45.0, "elevation": 10.0}])
    v = m["sources"]["s1"]
    assert v["id_switches"] == 1
    assert m["sources"]["s2"]["id_switches"] == 0
    assert v["detection_rate"] == 1.0
    assert v["track_id"] == 7  # matched 6 s of 10
    assert v["matched_ids"] == {"1": pytest.approx(4.0, abs=DT), "7": pytest.approx(6.0, abs=DT)}
    assert m["summary"]["id_switches"] == 1


def test_id_switch_counted_across_a_gap(tmp_path):
    # lost for a second, then found again under a new id: one switch; found under the old id: none
    when = [(0, 3), (4, 10)]
    m = run(tmp_path, TWO[:1], [{"id": lambda t: np.where(t < 3.5, 1, 2), "azimuth": 45.0, "when": when}])
    assert m["sources"]["s1"]["id_switches"] == 1
    assert m["sources"]["s1"]["detection_rate"] == pytest.approx(0.9, abs=0.002)
    m = run(tmp_path, TWO[:1], [{"id": 1, "azimuth": 45.0, "when": when}])
    assert m["sources"]["s1"]["id_switches"] == 0


def test_false_tracks(tmp_path):
    sources = [{"name": "s1", "azimuth": 45.0}, {"name": "quiet", "azimuth": 135.0, "active": [(8, 9)]}]
    tracks = [{"id": 1, "azimuth": 45.0},
              {"id": 5, "azimuth": -90.0, "when": [(1.0, 2.5)]},   # 1.5 s far from everything
              {"id": 6, "azimuth": 0.0, "elevation": 60.0, "when": [(5.0, 5.5)]},  # 0.5 s
              {"id": 8, "azimuth": 138.0}]  # near a source that is silent most of the time: not false
    m = run(tmp_path, sources, tracks)
    ft = m["false_tracks"]
    assert ft["false_track_s"] == pytest.approx(2.0, abs=2 * DT)
    assert ft["longest_false_track_s"] == pytest.approx(1.5, abs=2 * DT)
    assert set(ft["by_id"]) == {"5", "6"}
    assert ft["by_id"]["6"]["false_s"] == pytest.approx(0.5, abs=2 * DT)
    assert m["sources"]["quiet"]["detection_rate"] == 1.0
    assert m["sources"]["quiet"]["track_id"] == 8


def test_longest_false_track_is_the_longest_unbroken_run(tmp_path):
    tracks = [{"id": 3, "azimuth": -90.0, "when": [(1.0, 1.4), (2.0, 2.7), (3.0, 3.3)]}]
    m = run(tmp_path, TWO[:1], tracks, duration=5.0)
    assert m["false_tracks"]["false_track_s"] == pytest.approx(1.4, abs=3 * DT)
    assert m["false_tracks"]["longest_false_track_s"] == pytest.approx(0.7, abs=2 * DT)


def _crossing_scene():
    # s1 goes from azimuth -60 to +60 over 10 s, s2 the other way; they cross at t = 5 s
    return [{"name": "s1", "azimuth": lambda t: -60 + 12 * t},
            {"name": "s2", "azimuth": lambda t: 60 - 12 * t}]


def test_crossing_with_kept_ids(tmp_path):
    tracks = [{"id": 1, "azimuth": lambda t: -60 + 12 * t}, {"id": 2, "azimuth": lambda t: 60 - 12 * t}]
    m = run(tmp_path, _crossing_scene(), tracks)
    (c,) = m["crossings"]
    assert c["t"] == pytest.approx(5.0, abs=DT)
    assert c["min_separation_deg"] < 1.0
    assert c["swapped"] is False
    assert c["kept"] == {"s1": True, "s2": True}
    assert c["ids_before"] == {"s1": 1, "s2": 2} and c["ids_after"] == {"s1": 1, "s2": 2}
    assert m["summary"]["swaps"] == 0 and m["summary"]["crossings"] == 1


def test_swap_after_a_crossing(tmp_path):
    # each track bounces back at the meeting point: id 1 follows s1 then s2
    tracks = [{"id": 1, "azimuth": lambda t: -np.abs(60 - 12 * t)},
              {"id": 2, "azimuth": lambda t: np.abs(60 - 12 * t)}]
    m = run(tmp_path, _crossing_scene(), tracks)
    (c,) = m["crossings"]
    assert c["swapped"] is True
    assert c["ids_before"] == {"s1": 1, "s2": 2} and c["ids_after"] == {"s1": 2, "s2": 1}
    assert c["kept"] == {"s1": False, "s2": False}
    assert m["summary"]["swaps"] == 1
    # a swap shows as an id switch of each source too
    assert m["sources"]["s1"]["id_switches"] == 1 and m["sources"]["s2"]["id_switches"] == 1


def test_crossing_undecided_when_a_source_is_lost_after_it(tmp_path):
    tracks = [{"id": 1, "azimuth": lambda t: -60 + 12 * t},
              {"id": 2, "azimuth": lambda t: 60 - 12 * t, "when": [(0, 4.5)]}]
    m = run(tmp_path, _crossing_scene(), tracks)
    (c,) = m["crossings"]
    assert c["swapped"] is None and c["ids_after"]["s2"] is None
    assert m["summary"]["undecided_crossings"] == 1


def test_no_crossing_for_static_sources_90_degrees_apart(tmp_path):
    m = run(tmp_path, TWO, [])
    assert m["crossings"] == [] and m["summary"]["detection_rate"] == 0.0


def test_missed_onset(tmp_path):
    sources = [{"name": "s1", "azimuth": 30.0, "active": [(1.0, 4.0), (5.0, 8.0)]}]
    m = run(tmp_path, sources, [{"id": 1, "azimuth": 30.0, "when": [(1.5, 10.0)]}])
    v = m["sources"]["s1"]
    assert v["onset_latency_s"] == pytest.approx(0.5, abs=FT)
    assert v["segment_latency_s"][0] == pytest.approx(0.5, abs=FT)
    assert v["segment_latency_s"][1] == pytest.approx(0.0, abs=FT)
    assert v["detection_rate"] == pytest.approx(5.5 / 6.0, abs=0.003)
    assert v["active_s"] == pytest.approx(6.0, abs=DT)
    # the track near the silent source is not false
    assert m["false_tracks"]["false_track_s"] == 0


def test_a_segment_never_detected(tmp_path):
    sources = [{"name": "s1", "azimuth": 30.0, "active": [(1.0, 2.0), (5.0, 8.0)]}]
    m = run(tmp_path, sources, [{"id": 1, "azimuth": 30.0, "when": [(5.2, 10.0)]}])
    v = m["sources"]["s1"]
    assert v["segment_latency_s"][0] is None and v["missed_segments"] == 1
    assert v["onset_latency_s"] == pytest.approx(4.2, abs=FT)


def test_assignment_is_one_to_one(tmp_path):
    # two sources 5 degrees apart and one track between them: only one of them is detected
    sources = [{"name": "a", "azimuth": 0.0}, {"name": "b", "azimuth": 5.0}]
    m = run(tmp_path, sources, [{"id": 1, "azimuth": 2.0}], duration=2.0)
    assert m["summary"]["detection_rate"] == pytest.approx(0.5)
    assert {m["sources"]["a"]["track_id"], m["sources"]["b"]["track_id"]} == {1, None}


def test_assignment_maximises_matches_within_the_gate(tmp_path):
    # greedy nearest-first would pair a with x (2 deg) and leave b 18 deg from y; the gated
    # assignment pairs a-y and b-x (8 deg each) and detects both
    sources = [{"name": "a", "azimuth": 0.0}, {"name": "b", "azimuth": 10.0}]
    m = run(tmp_path, sources, [{"id": 1, "azimuth": 2.0}, {"id": 2, "azimuth": -8.0}], duration=2.0)
    assert m["summary"]["detection_rate"] == 1.0
    assert m["sources"]["a"]["track_id"] == 2 and m["sources"]["b"]["track_id"] == 1
    assert m["summary"]["loc_error_mean_deg"] == pytest.approx(8.0, abs=1e-6)


def test_min_activity_ignores_weak_tracks(tmp_path):
    tracks = [{"id": 1, "azimuth": 45.0, "activity": lambda t: np.where(t < 5, 0.05, 0.9)}]
    write_truth(tmp_path / "sim", 10.0, TWO[:1])
    write_tracks(tmp_path / "run", frame_times(10.0), tracks)
    m = evaluate(tmp_path / "run", tmp_path / "sim", audio=False, min_activity=0.5)
    assert m["summary"]["detection_rate"] == pytest.approx(0.5, abs=0.002)


def test_tracks_past_the_end_of_the_run_count_as_missed(tmp_path):
    write_truth(tmp_path / "sim", 10.0, TWO[:1])
    write_tracks(tmp_path / "run", frame_times(6.0), [{"id": 1, "azimuth": 45.0}])
    m = evaluate(tmp_path / "run", tmp_path / "sim", audio=False)
    assert m["summary"]["detection_rate"] == pytest.approx(0.6, abs=0.002)
    assert any("before the truth" in n for n in m["notes"])


def test_great_circle_matches_known_angles():
    a = direction(np.array([0.0, 0.0, 90.0, 10.0]), np.array([0.0, 0.0, 0.0, 89.0]))
    b = direction(np.array([1e-4, 180.0, -90.0, 190.0]), np.array([0.0, 0.0, 0.0, 89.0]))
    np.testing.assert_allclose(great_circle_deg(a, b), [1e-4, 180.0, 180.0, 2.0], atol=1e-7)


def test_close_tracks_at_a_crossing_do_not_flip_every_frame(tmp_path):
    # both tracks are within the gate of both sources for about a second around the crossing; a
    # distance-only assignment would flip ids back and forth there
    tracks = [{"id": 1, "azimuth": lambda t: -np.abs(60 - 12 * t) + 3},
              {"id": 2, "azimuth": lambda t: np.abs(60 - 12 * t)}]
    m = run(tmp_path, _crossing_scene(), tracks)
    assert m["sources"]["s1"]["id_switches"] == 1 and m["sources"]["s2"]["id_switches"] == 1
    assert m["crossings"][0]["swapped"] is True


def test_a_planar_array_is_scored_on_the_side_its_localizers_report(tmp_path):
    # a horizontal board hears a talker 15 deg below it as one 15 deg above, and reports it above: scored against
    # the folded truth that is a match; a 3-D array's truth stays as it is, so there it is 30 deg off
    below = [{"name": "s1", "azimuth": 30.0, "elevation": -15.0}]
    above = [{"id": 1, "azimuth": 30.0, "elevation": 15.0}]
    board = {"positions": [[0.03, 0.0, 0.0], [0.0, 0.03, 0.0], [-0.03, 0.0, 0.0], [0.0, -0.03, 0.0]]}
    cube = {"positions": [[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)]}
    for array, detected in ((board, 1.0), (cube, 0.0)):
        truth = write_truth(tmp_path / str(detected) / "sim", 2.0, below, array=array)
        write_tracks(tmp_path / str(detected) / "run", frame_times(2.0), above)
        m = evaluate(tmp_path / str(detected) / "run", truth, audio=False)
        assert m["summary"]["detection_rate"] == detected
