"""Bad parameter values through the real ``flowears check``: every one is an error with its file:line:col.

Typed list and mapping parameters, cross-parameter checks (``Block.check_params``), checks against the
stream in ``derive`` (band and Nyquist, array geometry, microphone counts), each asserting the exact
message and position.  Nothing renders a simulation: the ManyEars graph reads a short noise WAV.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import jsonschema
import pytest

from flowears.block import Block, ParamProblems
from flowears.cli import main
from flowears.params import Param, ParamError
from flowears.reference import _param_schema, block_text
from tests.conftest import ROOT, write_noise

MANYEARS = ROOT / "graphs" / "manyears.yaml"
CLI = "<command line>:1:1"

# A small graph: the parameters under test go in {loc} (line 5) and {track} (line 6).
SMALL = """flowears: 1
blocks:
  src: {{type: io.FileSource, path: {wav}, array: {array}}}
  stft: {{type: dsp.Stft, frame: 1024}}
  loc: {{type: {loc_type}, {loc}}}
  track: {{type: {track_type}, {track}}}
connect:
  - src -> stft -> loc -> track
"""
LOC, TRACK = "g.yaml:5:28", "g.yaml:6:31"   # with loc.SrpPhat and track.Kalman
MUSIC_LOC, PF_TRACK = "g.yaml:5:26", "g.yaml:6:39"
LINE8 = "name: line8\nmicrophones:\n" + "".join(f"  - [0.0{i}, 0.0, 0.0]\n" for i in range(8))
PAIR = "name: pair\nmicrophones:\n  - [0.0, 0.0, 0.0]\n  - [0.1, 0.0, 0.0]\n"
CONE = ("a full-sphere search cannot tell apart the directions on a cone around the line through them (they "
        "give the same delays), and this block offers no ring grid; use an array with 3 or more microphones "
        "not all on one line")


@dataclass
class Case:
    id: str
    want: list[tuple[str, str]]               # (position, message); "LOC" in a position: the loc block's line
    sets: list[str] = field(default_factory=list)
    args: list[str] = field(default_factory=list)
    small: dict[str, str] | None = None       # None: the shipped ManyEars graph


def small(loc: str = "count: 2", track: str = "slots: 4", loc_type: str = "loc.SrpPhat",
          track_type: str = "track.Kalman", array: str = "cube8", wav: str = "in8.wav") -> dict[str, str]:
    return dict(loc=loc, track=track, loc_type=loc_type, track_type=track_type, array=array, wav=wav)


KALMAN, PF, SRP, MUSIC = "block 'track' (track.Kalman)", "block 'track' (track.ParticleFilter)", \
    "block 'loc' (loc.SrpPhat)", "block 'loc' (loc.Music)"

CASES = [
    # typed lists, from the command line
    Case("motion_one_number", [(CLI, f"{KALMAN}: parameter 'motion' needs 2 numbers [alpha, beta], got 1 ([1])")],
         sets=["track.motion=[1]"]),
    Case("motion_scalar", [(CLI, f"{KALMAN}: parameter 'motion' needs a list of 2 numbers [alpha, beta], got 0.5")],
         sets=["track.motion=0.5"]),
    Case("motion_negative", [(CLI, f"{KALMAN}: parameter 'motion' item 0 (alpha) must be >= 0 1/s; got -1.0 1/s")],
         sets=["track.motion=[-1, 0.2]"]),
    Case("still_motion_zero_beta",
         [(CLI, f"{KALMAN}: parameter 'still_motion' item 1 (beta) must be > 0 1/s; got 0.0 1/s")],
         sets=["track.still_motion=[0.5, 0]"]),
    Case("still_motion_three", [(CLI, f"{KALMAN}: parameter 'still_motion' needs 2 numbers [alpha, beta], got 3 "
                                      "([0.5, 'x', 1])")], sets=["track.still_motion=[0.5, x, 1]"]),
    Case("probabilities_every_bad_item", [(CLI, f"{SRP}: parameter 'probabilities' item 0 must be <= 1; got 5.0"),
                                          (CLI, f"{SRP}: parameter 'probabilities' item 1 needs a number, got 'abc'")],
         sets=["loc.probabilities=[5,abc]"]),
    Case("probabilities_not_a_list", [(CLI, f"{SRP}: parameter 'probabilities' needs a list of numbers, got 'high'")],
         sets=["loc.probabilities=high"]),
    # typed mappings: io.AudioInput's device_options are io.DeviceSource's parameters
    Case("device_options_typo", [(CLI, "block 'src' (io.AudioInput): parameter 'device_options' key 'buffr' is not "
                                       "a parameter of io.DeviceSource (did you mean 'buffer'?)")],
         sets=["src.device_options={buffr: 1}"]),
    Case("device_options_own_parameter", [(CLI, "block 'src' (io.AudioInput): parameter 'device_options' key 'hop' "
                                                "is set by the block itself: give hop as its own parameter, not in "
                                                "device_options")], sets=["src.device_options={hop: 256}"]),
    Case("device_options_bad_value", [(CLI, "block 'src' (io.AudioInput): parameter 'device_options' key "
                                            "'latency' must be > 0 s; got -1.0 s")],
         sets=["src.device_options={latency: -1}"]),
    Case("device_options_channel_map_item", [(CLI, "block 'src' (io.AudioInput): parameter 'device_options' key "
                                                   "'channel_map' item 1 must be >= 0; got -2")],
         sets=["src.device_options={channel_map: [0, -2]}"]),
    Case("device_options_not_a_mapping", [(CLI, "block 'src' (io.AudioInput): parameter 'device_options' needs a "
                                                "mapping, got 5")], sets=["src.device_options=5"]),
    # cross-parameter checks (Block.check_params)
    Case("f_low_above_f_high", [(CLI, f"{SRP}: parameter 'f_low' must be below f_high (6000 Hz); got 7000 Hz")],
         sets=["loc.f_low=7000"]),
    Case("f_high_argument_below_f_low", [("LOC", f"{SRP}: parameter 'f_low' must be below f_high (50 Hz); "
                                                 "got 100 Hz")], args=["f_high=50"]),
    Case("projection_with_smoothing", [(CLI, f"{SRP}: parameter 'removal' 'projection' works on single frames: set "
                                             "smoothing to 0 (it is 0.03 s), or use removal 'clean'")],
         sets=["loc.removal=projection"]),
    Case("confirm_after_probation", [(CLI, f"{KALMAN}: parameter 'confirm_time' must be <= probation_time (0.5 s), "
                                           "or no new track is confirmed before it is dropped; got 0.6 s")],
         sets=["track.confirm_time=0.6"]),
    Case("delete_time_max_below_delete_time",
         [(CLI, f"{KALMAN}: parameter 'delete_time_max' must be >= delete_time (0.35 s): the allowance grows from "
                "delete_time to it; got 0.2 s")], sets=["track.delete_time_max=0.2"]),
    Case("priors_sum_to_one", [(CLI, f"{KALMAN}: parameter 'p_new' plus p_false (0.6) must be below 1, leaving a "
                                     "prior for the tracked sources; got 0.5")],
         sets=["track.p_false=0.6", "track.p_new=0.5"]),
    Case("gss_unstable_step", [(CLI, "block 'sep' (sep.Gss): parameter 'j1_weight' times mu must be at most 0.375, "
                                     "or the decorrelation step is unstable; got 2 x 0.2 = 0.4")],
         sets=["sep.mu=0.2", "sep.j1_weight=2"]),
    # checks against the stream (derive): band and Nyquist, source distance, microphone counts
    Case("f_low_above_nyquist", [(CLI, f"{SRP}: parameter 'f_low' must be below the Nyquist frequency 24000 Hz of "
                                       "the stream (sample rate 48000 Hz, from file in8.wav); got 30000 Hz")],
         sets=["loc.f_low=30000", "loc.f_high=40000"]),
    Case("band_between_bins", [(CLI, f"{SRP}: parameter 'f_low' leaves no frequency bin below f_high: the band "
                                     "100-110 Hz falls between two bins, 46.875 Hz apart (sample rate 48000 Hz, "
                                     "from file in8.wav; frame 1024); widen the band")],
         sets=["loc.f_low=100", "loc.f_high=110"]),
    Case("source_inside_array", [(CLI, f"{SRP}: parameter 'source_distance' 0.1 m puts the sources inside the array "
                                       "cube8 (its microphones reach 0.28 m from their centroid); give the talkers' "
                                       "distance, or null for plane waves")], sets=["loc.source_distance=0.1"]),
    # typed lists and cross-checks written in a graph file: the position of the parameter
    Case("yaml_motion_three", [(TRACK, f"{KALMAN}: parameter 'motion' needs 2 numbers [alpha, beta], got 3 "
                                       "([1, 2, 3])")], small=small(track="motion: [1, 2, 3]")),
    Case("yaml_probabilities_item", [(LOC, f"{SRP}: parameter 'probabilities' item 1 must be <= 1; got 2.0")],
         small=small(loc="probabilities: [0.3, 2]")),
    Case("yaml_state_ratios_two", [(PF_TRACK, f"{PF}: parameter 'state_ratios' needs 3 numbers [stationary, "
                                           "constant_velocity, excitation], got 2 ([1, 2])")],
         small=small(track="state_ratios: [1, 2]", track_type="track.ParticleFilter")),
    Case("yaml_state_ratios_zero_sum", [(PF_TRACK, f"{PF}: parameter 'state_ratios' needs a positive sum, got [0.0, "
                                                "0.0, 0.0]: no particle would have a motion state")],
         small=small(track="state_ratios: [0, 0, 0]", track_type="track.ParticleFilter")),
    Case("yaml_stationary_item", [(PF_TRACK, f"{PF}: parameter 'stationary' item 1 (beta) needs a number, got 'slow'")],
         small=small(track="stationary: [2.0, slow]", track_type="track.ParticleFilter")),
    Case("yaml_music_band", [(MUSIC_LOC, f"{MUSIC}: parameter 'f_low' must be below f_high (4000 Hz); got 4000 Hz")],
         small=small(loc="f_low: 4000", loc_type="loc.Music")),
    # array geometry against the full-sphere search
    Case("yaml_collinear_array", [(LOC, f"{SRP}: parameter 'array' line8 (line8.yaml) has its 8 microphones on one "
                                        f"line: {CONE}")], small=small(loc="array: line8.yaml")),
    Case("yaml_two_microphones", [("g.yaml:5:3", f"{SRP}: the array pair (pair.yaml) has only 2 microphones: {CONE} "
                                                 "(the stream's array, from parameter array of io.FileSource)")],
         small=small(loc="count: 2", array="pair.yaml", wav="in2.wav")),
    Case("yaml_two_microphones_music", [("g.yaml:5:3", f"{MUSIC}: the array pair (pair.yaml) has only 2 microphones: "
                                                       f"{CONE} (the stream's array, from parameter array of "
                                                       "io.FileSource)")],
         small=small(loc="count: 2", array="pair.yaml", wav="in2.wav", loc_type="loc.Music")),
    Case("yaml_loc_array_of_other_size", [("g.yaml:8:12", "size mismatch at loc.spectra: M = 4 (derived by loc "
                                                          "(loc.SrpPhat)) but stft.spectra gives M = 8 (derived by src "
                                                          "(io.FileSource), via src.samples)")],
         small=small(loc="array: respeaker_4mic_hat")),
]


def _errors(text: str) -> list[tuple[str, str]]:
    return re.findall(r"^(.+?:\d+:\d+): error: (.*)$", text, re.M)


def _loc_pos() -> str:
    """Where the shipped graph declares its loc block (read from the file, so comments may move it)."""
    lines = MANYEARS.read_text().splitlines()
    line = next(i for i, text in enumerate(lines, 1) if text.startswith("  loc:"))
    return f"{MANYEARS}:{line}:3"


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_noise(tmp_path / "in8.wav", 0.1, channels=8)
    write_noise(tmp_path / "in2.wav", 0.1, channels=2)
    (tmp_path / "line8.yaml").write_text(LINE8)
    (tmp_path / "pair.yaml").write_text(PAIR)
    return tmp_path


def test_the_corpus_is_large_enough():
    assert len(CASES) >= 25
    assert len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_parameter_is_a_check_error(case: Case, folder: Path, capsys):
    if case.small is None:
        argv = ["check", str(MANYEARS), "-a", f"input={folder / 'in8.wav'}"]
    else:
        (folder / "g.yaml").write_text(SMALL.format(**case.small))
        argv = ["check", "g.yaml"]
    for a in case.args:
        argv += ["-a", a]
    for s in case.sets:
        argv += ["--set", s]
    code = main(argv)
    err = capsys.readouterr().err
    want = [(_loc_pos() if pos == "LOC" else pos, message) for pos, message in case.want]
    assert _errors(err) == want, err
    assert code == 2
    assert "Traceback" not in err and "internal error" not in err


@pytest.mark.parametrize("array", sorted(p.stem for p in (ROOT / "hardware" / "arrays").glob("*.yaml")))
def test_every_shipped_array_checks_in_the_shipped_graph(array: str, folder: Path, capsys):
    """Planar boards included: their mirror ambiguity is documented (blocks/loc/planar.py), not an error."""
    from flowears.arrays import MicArray

    wav = folder / f"{array}.wav"
    write_noise(wav, 0.05, channels=MicArray.from_param(array).count)
    assert main(["check", str(MANYEARS), "-a", f"input={wav}", "-a", f"array={array}"]) == 0, capsys.readouterr().err


# ---------------------------------------------------------------------------------- Param features
def test_typed_list_converts_items_and_names_each_bad_one():
    p = Param(list[float], default=[0.5, 0.2], names=("alpha", "beta"), ge=0, unit="1/s")
    assert p.convert([1, 2]) == [1.0, 2.0] and all(isinstance(v, float) for v in p.convert([1, 2]))
    assert p.convert((3, 4)) == [3.0, 4.0]
    with pytest.raises(ParamError) as exc:
        p.convert([-1, "x"])
    assert exc.value.problems == ["item 0 (alpha) must be >= 0 1/s; got -1.0 1/s",
                                  "item 1 (beta) needs a number, got 'x'"]
    assert p.type_name() == "list[float]" and p.length_range() == (2, 2)
    assert p.bounds_text() == "2 numbers [alpha, beta]; each >= 0"


def test_list_length_ranges_and_integer_items():
    p = Param(list[int], length=(1, 3), ge=0)
    assert p.convert([0, 2.0]) == [0, 2]
    for value, message in (([], "needs 1 to 3 integers, got 0 ([])"),
                           ([1, 2, 3, 4], "needs 1 to 3 integers, got 4 ([1, 2, 3, 4])"),
                           ([0.5], "item 0 needs an integer, got 0.5"), ([True], "item 0 needs an integer, got True")):
        with pytest.raises(ParamError) as exc:
            p.convert(value)
        assert str(exc.value) == message
    assert Param(list[str], length=(1, None)).count_text() == "at least 1 string"
    assert Param(list).convert(["anything", 1]) == ["anything", 1]


def test_nan_is_not_a_number_for_a_float_parameter():
    with pytest.raises(ParamError, match="needs a number, got NaN"):
        Param(float).convert(float("nan"))


def test_typed_mapping_values_and_fields():
    values = Param(dict[str, float], gt=0)
    assert values.convert({"a": 1}) == {"a": 1.0}
    with pytest.raises(ParamError, match=r"^key 'b' must be > 0; got -1.0$"):
        values.convert({"a": 1, "b": -1})
    fields = Param(dict, fields={"rate": Param(float, gt=0, unit="Hz"), "name": Param(str, default="x")},
                   exclude=("name",))
    fields.name = "options"
    assert fields.convert({"rate": 16000}) == {"rate": 16000.0}
    with pytest.raises(ParamError) as exc:
        fields.convert({"rte": 1, "name": "y"})
    assert exc.value.problems == ["key 'rte' is not a parameter of 'options' (did you mean 'rate'?)",
                                  "key 'name' is set by the block itself: give name as its own parameter, "
                                  "not in options"]


def test_a_default_that_does_not_fit_fails_at_class_creation():
    with pytest.raises((TypeError, RuntimeError)) as exc:  # Python < 3.12 wraps it in a RuntimeError
        class Bad(Block):
            motion = Param(list[float], default=[1], length=2)
    error = exc.value.__cause__ if isinstance(exc.value, RuntimeError) else exc.value
    assert isinstance(error, TypeError) and str(error) == "Bad.motion: default [1] needs 2 numbers, got 1 ([1])"
    with pytest.raises(TypeError, match="length= and names= are for list parameters"):
        Param(float, length=2)


class _Band(Block):
    low = Param(float, default=100.0, ge=0, unit="Hz")
    high = Param(float, default=4000.0, gt=0, unit="Hz")
    gains = Param(list[float], default=[1.0], length=(1, None))

    def check_params(self) -> list[tuple[str, str]]:
        return [("low", f"must be below high ({self.high:g} Hz)")] if self.low >= self.high else []


def test_check_params_runs_after_conversion_and_raises_every_problem():
    assert _Band(low=10).low == 10.0
    with pytest.raises(ParamProblems) as exc:
        _Band(low=5000)
    assert exc.value.problems == [("low", "must be below high (4000 Hz)")]
    assert str(exc.value) == "parameter 'low' must be below high (4000 Hz)"
    with pytest.raises(ParamProblems) as exc:  # a value that does not convert: no cross-check on it
        _Band(low="x", high=1, gains=[1, "a"])
    assert exc.value.problems == [("low", "needs a number, got 'x'"), ("gains", "item 1 needs a number, got 'a'")]


def test_reference_and_schema_show_items_length_and_bounds():
    from flowears.blocks.track import Kalman

    text = block_text(Kalman)
    assert "motion              list[float] = [0.5, 0.2] 1/s  (2 numbers [alpha, beta]; each >= 0)" in text
    schema = _param_schema(Kalman.params["motion"])
    array = schema["anyOf"][0]
    assert array["type"] == "array" and array["minItems"] == 2 and array["maxItems"] == 2
    assert array["items"]["anyOf"][0] == {"type": "number", "minimum": 0}
    jsonschema.validate([0.5, 0.2], schema)
    jsonschema.validate("${motion}", schema)
    for bad in ([0.5], [0.5, -1], [0.5, "x"], 0.5):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema)
    from flowears.blocks.io.audio_input import AudioInput

    options = _param_schema(AudioInput.params["device_options"])
    jsonschema.validate({"buffer": 1.0, "profile": None}, options)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"buffr": 1.0}, options)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"hop": 256}, options)
