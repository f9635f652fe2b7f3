"""Live tuning without a browser: the block API, the scheduler's frame boundary, the library's tunable blocks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import soundfile as sf

from flowears import api
from flowears.block import Block, ParamProblems
from flowears.monitor.hub import RunHub
from flowears.params import Param
from flowears.ports import In, Samples
from flowears.runinfo import RunRecord
from flowears.scheduler import Retune, RunOptions, Scheduler
from tests.conftest import ROOT, write_noise

MANYEARS = ROOT / "graphs" / "manyears.yaml"
# one value for every parameter the library marks tunable in the standard graph (none is its default there)
TUNED = {"noise.alpha_d": 0.9, "noise.delta": 4.0, "weight.alpha_d": 0.2, "weight.gamma": 0.4, "weight.delta": 1.2,
         "loc.e_t": 0.003, "loc.probabilities": [0.4, 0.2, 0.05], "sep.mu": 0.1, "sep.j1_weight": 2.0,
         "post.eta": 0.2, "post.q_max": 0.8, "post.g_min": 0.2,
         # the tracker's multi-source logic (its filters' motion models are not tunable)
         "track.new_threshold": 0.4, "track.new_min_separation": 12.0, "track.confirm_level": 0.6,
         "track.confirm_time": 0.15, "track.probation_time": 0.6, "track.evidence_level": 0.35,
         "track.delete_time": 0.3, "track.delete_time_max": 0.6, "track.establish_time": 0.8,
         "track.moving_speed": 30.0, "track.p_false": 0.04, "track.p_new": 0.006, "track.p_active_active": 0.75,
         "track.p_inactive_active": 0.25, "track.p_b": 0.1, "track.p_m": 0.8, "track.p0": 0.45,
         "track.revive": False, "track.revive_time": 20.0, "track.merge": False, "track.handover_separation": 20.0}
TAPS = ["noise.noise", "weight.weights", "loc.potentials", "track.tracks", "sep.separated", "post.postfiltered"]
FRAMES = 120   # 1.3 s of the demo: the talkers have started


class AtFrame:
    """A run observer that asks for one change once the run reaches ``frame`` (the scheduler's protocol)."""

    def __init__(self, frame: int, changes: dict[str, dict]) -> None:
        self.frame, self.changes, self.done = frame, changes, []
        self.scheduler = None

    def run_started(self, scheduler):
        self.scheduler = scheduler

    def take_tuning(self):
        if self.changes and self.scheduler.clock.frames >= self.frame:
            changes, self.changes = self.changes, {}
            return [Retune(b, c) for b, c in changes.items()]
        return []

    def tuned(self, retune):
        self.done.append(retune)

    def batch_done(self, frame, n, outputs):
        pass


def by_block(sets: dict) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for key, value in sets.items():
        b, _, p = key.rpartition(".")
        out.setdefault(b, {})[p] = value
    return out


def run_standard(out, sets=None, observer=None, batch=16):
    checked = api.load(MANYEARS, sets=sets)
    options = RunOptions(batch=batch, taps=TAPS, max_frames=FRAMES, processes=1, observer=observer, output_dir=out)
    return Scheduler(checked, options).run().taps


class Pair(Block):
    samples = In(Samples("M", "H"))
    lo = Param(float, default=1.0, tunable=True, unit="dB", le=10)
    hi = Param(float, default=2.0, tunable=True)
    fixed = Param(int, default=3)

    def check_params(self):
        return [("lo", f"must be below hi ({self.hi:g}); got {self.lo:g}")] if self.lo >= self.hi else []


def test_check_tuning_uses_the_graph_checks_and_leaves_the_block_as_it_was():
    b = Pair()
    with pytest.raises(ParamProblems) as exc:
        b.check_tuning({"lo": 5.0})
    assert exc.value.problems == [("lo", "must be below hi (2); got 5")]
    with pytest.raises(ParamProblems) as exc:
        b.check_tuning({"lo": 11.0, "fixed": 4, "hii": 3.0})
    assert exc.value.problems == [("lo", "must be <= 10 dB; got 11.0 dB"),
                                  ("fixed", "is not tunable while running (give it with --set and run again)"),
                                  ("hii", "unknown parameter; did you mean 'hi'?")]
    assert b.check_tuning({"lo": 5, "hi": 6}) == {"lo": 5.0, "hi": 6.0} and (b.lo, b.hi) == (1.0, 2.0)
    assert b.tune({"lo": 5, "hi": 6}) == {"lo": 5.0, "hi": 6.0} and (b.lo, b.hi) == (5.0, 6.0)
    assert b.tune({"lo": 5.0, "hi": 7.0}) == {"hi": 7.0}     # only what changed
    assert set(Pair.tunable_params()) == {"lo", "hi"}


def test_a_parameter_that_sets_a_size_or_names_an_output_cannot_be_tunable():
    with pytest.raises(TypeError, match="cannot be tunable"):
        Param(int, default=4, bind="Q", tunable=True)
    with pytest.raises(TypeError, match="cannot be tunable"):
        Param(str, default="a.wav", output="file", tunable=True)


def test_the_library_marks_the_issue_parameters_tunable():
    checked = api.load(MANYEARS)
    tunable = {f"{b}.{p}" for b, block in checked.blocks.items() for p in block.tunable_params()}
    # every tunable parameter of the standard graph is in TUNED, so the test below checks its block's hook:
    # a parameter made tunable (a tracker's, say) goes there with a value that is not its default
    assert tunable == set(TUNED)
    # a bad cross-parameter value is refused with the block's own check
    with pytest.raises(ParamProblems, match=r"times mu must be at most 0\.375"):
        checked.blocks["sep"].check_tuning({"j1_weight": 10.0})


def test_a_change_reaches_the_block_at_a_frame_boundary_whatever_the_batch(tmp_path):
    write_noise(tmp_path / "in.wav", 0.5, channels=2)
    x, rate = sf.read(tmp_path / "in.wav", dtype="float32")
    graph = tmp_path / "g.yaml"
    graph.write_text("flowears: 1\nblocks:\n  src: {type: io.FileSource, path: in.wav, hop: 128}\n"
                     "  gain: {type: dsp.Gain}\n  out: {type: io.WavSink, path: out.wav}\n"
                     "connect:\n  - src -> gain -> out\n")
    for batch in (1, 4, 7):
        observer = AtFrame(20, {"gain": {"db": -6.0}})
        checked = api.load(graph)
        Scheduler(checked, RunOptions(batch=batch, output_dir=tmp_path, observer=observer)).run()
        (retune,) = observer.done
        boundary = -(-20 // batch) * batch        # the first batch boundary at or after frame 20
        assert retune.frame == boundary and retune.applied == {"db": -6.0} and retune.previous == {"db": 0.0}
        y, _ = sf.read(tmp_path / "out.wav", dtype="float32")
        cut = boundary * 128
        np.testing.assert_array_equal(y[:cut], x[:cut])
        np.testing.assert_allclose(y[cut:], x[cut:len(y)] * np.float32(10 ** (-6 / 20)), rtol=1e-6)


def test_tuned_at_the_first_frame_equals_the_graph_with_those_values(tmp_path):
    """Every tunable block of the standard graph updates what it derived in start (Block.retuned)."""
    observer = AtFrame(0, by_block(TUNED))
    tuned = run_standard(tmp_path, observer=observer)
    assert all(r.error is None for r in observer.done) and len(observer.done) == 6
    written = run_standard(tmp_path, sets=TUNED)
    for tap in TAPS:
        np.testing.assert_array_equal(tuned[tap], written[tap], err_msg=tap)
    default = run_standard(tmp_path)
    assert not np.array_equal(default["post.postfiltered"], written["post.postfiltered"])


def test_tuned_midway_keeps_the_state_and_changes_what_follows(tmp_path):
    observer = AtFrame(64, {"sep": {"mu": 0.1}, "post": {"g_min": 0.1}})
    tuned = run_standard(tmp_path, observer=observer)
    default = run_standard(tmp_path)
    for tap in ("sep.separated", "post.postfiltered"):
        np.testing.assert_array_equal(tuned[tap][:64], default[tap][:64])
        assert not np.array_equal(tuned[tap][64:], default[tap][64:])
    # the change continues the adaptation: it does not restart it from the geometry
    restarted = run_standard(tmp_path, sets={"sep.mu": 0.1})
    assert not np.array_equal(tuned["sep.separated"][64:], restarted["sep.separated"][64:])


def test_the_hub_logs_each_applied_change_in_run_json(tmp_path):
    checked = api.load(MANYEARS)
    record = RunRecord(tmp_path, "graphs/manyears.yaml", {}, {}, checked)
    record.started()
    hub = RunHub(checked, "graphs/manyears.yaml", on_tuned=record.tuned)
    hub.request_tuning("loc", {"e_t": 0.002})
    with pytest.raises(ParamProblems, match="must be > 0"):
        hub.request_tuning("loc", {"e_t": -1})
    Scheduler(checked, RunOptions(batch=8, max_frames=16, output_dir=tmp_path, observer=hub)).run()
    assert checked.blocks["loc"].e_t == 0.002 and checked.blocks["loc"].detection.e_t == 0.002
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["tuning"] == [{"frame": 0, "t": round(hub.streams.frame_time(0), 6), "block": "loc",
                               "param": "e_t", "value": 0.002, "previous": 0.0015}]
    assert info["array"]["name"] == "cube8" and len(info["array"]["positions"]) == 8
