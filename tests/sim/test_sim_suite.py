"""Randomized scene suites: determinism, disjoint splits, ranges of every generated scene, arrays and their
rates, the suite file's errors, and the smoke split simulated end to end (``flowears simulate --suite``)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from flowears.sim import load_scene
from flowears.sim.cli import main as cli_main
from flowears.sim.suite import INDEX_FILE, load_index, run_suite, write_scenes
from flowears.sim.suite_gen import generate_scene, scene_yaml
from flowears.sim.suite_spec import SuiteError, load_suite, shipped_arrays

SPLITS = ("dev", "test")

# The issue's ranges (issue 12); dev and test must be drawn from exactly these.
ISSUE = {"room_size": (3.0, 10.0), "rt60": (0.2, 1.2), "snr_db": (0.0, 30.0), "talkers": (1, 4),
         "pause": (0.3, 3.0), "speed": (0.3, 1.5), "distance": (0.7, 4.0), "elevation": (-20.0, 60.0)}

# Native rates from the sound-card profiles (hardware/devices, hardware/README.md), written out here so that
# a change in how the generator finds them is caught.
NATIVE = {"cube8": 48000, "manyears_robot8": 48000, "matrix_voice": 48000, "respeaker_4mic_hat": 16000,
          "respeaker_6mic": 16000, "respeaker_usb4": 16000, "sounds16_planar": 48000, "uma16": 48000,
          "uma8": 48000}


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> dict[str, list[Path]]:
    """The scene files of dev, test and smoke, written once (generation only, no simulation)."""
    root = tmp_path_factory.mktemp("suites")
    return {name: [p for _, p in write_scenes(load_suite(name), root / name)] for name in (*SPLITS, "smoke")}


# ------------------------------------------------------------------------------------------- determinism


def test_same_seed_same_scene_files_byte_for_byte(generated, tmp_path):
    for name in (*SPLITS, "smoke"):
        again = [p for _, p in write_scenes(load_suite(name), tmp_path / name)]
        assert [p.read_bytes() for p in again] == [p.read_bytes() for p in generated[name]], name
    # and in another interpreter, with another hash seed (nothing may depend on set or dict order)
    code = ("from flowears.sim.suite_gen import generate_scene, scene_yaml; from flowears.sim.suite_spec import "
            "load_suite; s = load_suite('dev', count=12); import sys; "
            "sys.stdout.write(''.join(scene_yaml(generate_scene(s, i), s) for i in range(12)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONHASHSEED": "12345"}).stdout
    assert out == "".join(p.read_text() for p in generated["dev"][:12])


def test_a_shorter_suite_is_a_prefix_of_the_longer(generated):
    spec = load_suite("dev", count=5)
    assert [scene_yaml(generate_scene(spec, i), spec) for i in range(5)] == \
        [p.read_text() for p in generated["dev"][:5]]


def test_splits_are_disjoint(generated):
    specs = {name: load_suite(name) for name in (*SPLITS, "smoke")}
    seeds = {name: set(s.seeds) for name, s in specs.items()}
    assert not seeds["dev"] & seeds["test"] and not (seeds["dev"] | seeds["test"]) & seeds["smoke"]
    # the scenes themselves (everything below the seed line: room, array, talkers, noise) differ too
    bodies = {name: {p.read_text().split("\nroom:", 1)[1] for p in paths} for name, paths in generated.items()}
    assert len(bodies["dev"]) == 100 and len(bodies["test"]) == 100
    assert not bodies["dev"] & bodies["test"] and not (bodies["dev"] | bodies["test"]) & bodies["smoke"]


# ------------------------------------------------------------------------------------------- ranges


def _centroid_frame(scene) -> tuple[np.ndarray, np.ndarray]:
    pose = scene.array.pose
    return pose.to_room(scene.array.mics.positions.mean(axis=0)), pose.rotation


def _speeds(traj) -> list[float]:
    wps = traj.waypoints
    out = []
    for a, b in zip(wps, wps[1:]):
        step = float(np.linalg.norm(np.subtract(b.value, a.value)))
        if step > 0:
            out.append(step / (b.t - a.t))
    return out


@pytest.mark.parametrize("name", SPLITS)
def test_dev_and_test_are_drawn_from_the_issue_ranges(name):
    spec = load_suite(name)
    for key, rng in ISSUE.items():
        assert getattr(spec, key) == rng, key
    assert spec.count == 100 and spec.arrays == shipped_arrays() and spec.rate is None
    assert 6.0 <= spec.duration[0] and spec.duration[1] <= 10.0


@pytest.mark.parametrize("name", (*SPLITS, "smoke"))
def test_every_scene_lies_within_the_suite_ranges(generated, name):
    spec = load_suite(name)
    index = json.loads(json.dumps([generate_scene(spec, i).entry() for i in range(spec.count)]))
    for path, entry in zip(generated[name], index):
        scene = load_scene(path)  # a valid scene file (every check of the scene format)
        where = f"{path.parent.name}"
        dims = np.asarray(scene.room.dimensions)
        assert all(spec.room_size[0] <= d <= spec.room_size[1] for d in dims[:2]), where
        assert spec.room_height[0] <= dims[2] <= spec.room_height[1], where
        assert spec.rt60[0] <= scene.room.rt60 <= spec.rt60[1], where
        assert scene.room.rt60 <= 0.19 * dims.mean(), where  # reachable below the image-source order cap
        assert spec.snr_db[0] <= scene.noise.snr_db <= spec.snr_db[1], where
        assert (scene.noise.diffuse is not None) or (scene.noise.fan is not None), where
        assert spec.talkers[0] <= len(scene.sources) <= spec.talkers[1], where
        assert spec.duration[0] <= scene.duration <= spec.duration[1], where
        assert scene.sample_rate == (spec.rate or NATIVE[entry["array"]]), where  # smoke: 16 kHz boards
        centroid, rot = _centroid_frame(scene)
        ts = np.arange(0.0, scene.duration + 1e-9, 0.01)
        for src in scene.sources:
            p = src.trajectory.room_positions(ts, scene.array.pose)
            v = (p - centroid) @ rot
            d = np.linalg.norm(v, axis=1)
            el = np.degrees(np.arcsin(v[:, 2] / d))
            assert spec.distance[0] <= d.min() and d.max() <= spec.distance[1], (where, src.name)
            assert spec.elevation[0] <= el.min() and el.max() <= spec.elevation[1], (where, src.name)
            assert np.all(p >= 0.3) and np.all(p <= dims - 0.3), (where, src.name)  # not inside a wall
            for s in _speeds(src.trajectory):
                assert spec.speed[0] <= s <= spec.speed[1], (where, src.name, s)
            assert src.speech is not None
            if entry["scenario"] == "onoff":
                assert src.speech.start >= 1.0 and src.speech.pause >= 1.5
            assert spec.pause[0] <= src.speech.pause <= spec.pause[1], (where, src.name)
        # the labels say what the scene is
        labels = set(scene.labels)
        moving = any(src.trajectory.moving for src in scene.sources)
        assert ("moving" in labels) == moving and ("static" in labels) == (not moving), where
        assert ("many-talkers" in labels) == (len(scene.sources) >= 3), where
        assert ("reverberant" in labels) == (scene.room.rt60 >= 0.7), where
        assert entry["array"] in labels and Path(scene.array.file).stem == entry["array"], where
        assert list(scene.labels) == entry["classes"], where
        if entry["scenario"] == "crossing":
            _assert_crossing(scene, centroid, rot, where)


def _assert_crossing(scene, centroid, rot, where) -> None:
    """The first two talkers walk past each other: their azimuth difference changes sign, once."""
    ts = np.arange(0.0, scene.duration + 1e-9, 0.01)
    az = []
    for src in scene.sources[:2]:
        v = (src.trajectory.room_positions(ts, scene.array.pose) - centroid) @ rot
        az.append(np.degrees(np.arctan2(v[:, 1], v[:, 0])))
    diff = (az[0] - az[1] + 180.0) % 360.0 - 180.0
    assert diff[0] * diff[-1] < 0 and abs(diff[0]) >= 20 and abs(diff[-1]) >= 20, where
    assert np.count_nonzero(np.diff(np.sign(diff[np.abs(diff) > 1e-6])) != 0) == 1, where


@pytest.mark.parametrize("name", SPLITS)
def test_every_array_scenario_and_class_appears(name):
    spec = load_suite(name)
    entries = [generate_scene(spec, i).entry() for i in range(spec.count)]
    assert {e["array"] for e in entries} == set(shipped_arrays()) == set(NATIVE)
    for e in entries:
        assert e["sample_rate"] == NATIVE[e["array"]], e["id"]
    classes = {c for e in entries for c in e["classes"]}
    assert {"static", "moving", "crossing", "onoff", "many-talkers", "reverberant"} <= classes
    assert {e["scenario"] for e in entries} == {"static", "moving", "crossing", "onoff"}
    assert {e["noise"] for e in entries} == {"diffuse", "directional", "both"}
    assert {e["talkers"] for e in entries} == {1, 2, 3, 4}
    assert sum("reverberant" in e["classes"] for e in entries) >= 20  # not a rarity


def test_smoke_is_small_and_at_16_khz():
    spec = load_suite("smoke")
    entries = [generate_scene(spec, i).entry() for i in range(spec.count)]
    assert len(entries) == 4 and all(e["sample_rate"] == 16000 and e["duration"] <= 5.0 for e in entries)
    assert {e["scenario"] for e in entries} == {"static", "moving", "crossing", "onoff"}


# ------------------------------------------------------------------------------------------- suite file errors


def test_suite_file_errors_name_file_line_and_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("seed: 1\ncount: 3\nduration: [6, 8]\ntalkers:\n  distanse: [1, 2]\n")
    with pytest.raises(SuiteError, match=r"bad.yaml:5:3: talkers.distanse: unknown key; did you mean 'distance'"):
        load_suite(path)
    path.write_text("seed: 1\ncount: 3\nduration: [8, 6]\n")
    with pytest.raises(SuiteError, match=r"bad.yaml:3:11: duration: low 8 is above high 6"):
        load_suite(path)
    path.write_text("seed: 1\ncount: 3\nduration: [6, 8]\narrays: [cube9]\n")
    with pytest.raises(SuiteError, match=r"bad.yaml:4:10: arrays\[0\]: no array 'cube9' in hardware/arrays"):
        load_suite(path)
    with pytest.raises(SuiteError, match="no suite 'nightly'; known suites: dev, smoke, test"):
        load_suite("nightly")


def test_cli_refuses_a_scene_and_a_suite_together(capsys):
    assert cli_main(["tests/scenes/static.yaml", "--suite", "smoke", "-o", "x"]) == 2
    assert "give a scene file or --suite NAME, one of them" in capsys.readouterr().err
    assert cli_main(["-o", "x"]) == 2


def test_a_folder_of_something_else_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(SuiteError, match="holds files that are not a suite's"):
        run_suite(load_suite("smoke"), tmp_path, simulate=False)
    index = run_suite(load_suite("smoke"), tmp_path / "s", simulate=False)
    assert [e["status"] for e in load_index(index)["scenes"]] == ["generated"] * 4
    with pytest.raises(SuiteError, match="holds suite 'smoke', not 'dev'"):
        run_suite(load_suite("dev", count=2), tmp_path / "s", simulate=False)


# ------------------------------------------------------------------------------------------- the smoke split, simulated


@pytest.fixture(scope="session")
def smoke_suite(tmp_path_factory) -> Path:
    """The smoke split simulated once per session (through the scene cache, so reruns are quick)."""
    return run_suite(load_suite("smoke"), tmp_path_factory.mktemp("smoke") / "smoke")


def test_smoke_split_simulates_with_truth(smoke_suite):
    index = load_index(smoke_suite)
    assert index["name"] == "smoke" and index["count"] == 4 and len(index["scenes"]) == 4
    for e in index["scenes"]:
        assert e["status"] == "ok", e
        folder = Path(e["folder"])
        assert Path(e["scene"]) == folder / "scene.yaml" and Path(e["truth"]) == folder / "truth.json"
        truth = json.loads((folder / "truth.json").read_text())
        info = sf.info(str(folder / "mixture.wav"))
        assert info.samplerate == e["sample_rate"] == truth["sample_rate"] == 16000
        assert info.channels == len(truth["array"]["positions"])
        assert math.isclose(info.frames / info.samplerate, e["duration"], abs_tol=1e-3)
        assert list(load_scene(folder / "scene.yaml").labels) == e["classes"]
        assert len(truth["sources"]) == e["talkers"]
        assert truth["room"]["rt60_target"] == e["rt60"]
        assert abs(truth["room"]["rt60_measured"] - e["rt60"]) <= 0.011 * e["rt60"]
        assert abs(truth["noise"]["snr_db_measured"] - e["snr_db"]) < 0.01
        for src in truth["sources"]:
            assert (folder / src["reverberant"]).is_file() and any(src["active"]), (e["id"], src["name"])


def test_smoke_rerun_from_the_command_line_reuses_the_cache(smoke_suite, capsys):
    out = smoke_suite.parent / "again"
    assert cli_main(["--suite", "smoke", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count(": cached") == 4, err
    first, again = smoke_suite.read_text(), (out / INDEX_FILE).read_text()
    assert again == first  # the index holds relative paths only: the same suite, the same index
    for e in json.loads(first)["scenes"]:
        a, b = smoke_suite.parent / e["mixture"], out / e["mixture"]
        assert a.read_bytes() == b.read_bytes()
    assert (out / "suite.yaml").read_text() == load_suite("smoke").text


def test_scene_labels_are_checked(tmp_path):
    text = ("duration: 1\nlabels: [{label}]\nroom: {{dimensions: [4, 4, 3], absorption: 0.5}}\n"
            "array: {{file: cube8, position: [2, 2, 1.2]}}\n"
            "sources: [{{name: s, speech: {{text: Hi., engine: fallback}}, position: [3, 3, 1.2]}}]\n")
    path = tmp_path / "s.yaml"
    path.write_text(text.format(label="moving, cube8"))
    assert load_scene(path).labels == ("moving", "cube8")
    path.write_text(text.format(label="'two words'"))
    with pytest.raises(Exception, match=r"s.yaml:2:10: labels\[0\]: 'two words' must be a plain label"):
        load_scene(path)
