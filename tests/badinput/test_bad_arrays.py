"""Bad microphone array files and inline positions: each error names the file, the microphone and what to fix.

The same messages reach ``flowears check`` at the ``array:`` parameter's line and column.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flowears import api
from flowears.arrays import MicArray
from flowears.cli import main
from flowears.params import ParamError

NEED = "an array file is a mapping with 'microphones:', a list of [x, y, z] in metres"

FILES = [  # id, file text, message after "arr.yaml: "
    ("nan", "microphones:\n  - [0, 0, 0]\n  - [.nan, 0, 0]\n",
     "microphone 1 (counting from 0): x = nan is not a finite number; give its position in metres"),
    ("inf", "microphones:\n  - [0, 0, 0]\n  - [0.1, 0, 0]\n  - [0, -.inf, 0]\n",
     "microphone 2 (counting from 0): y = -inf is not a finite number; give its position in metres"),
    ("coincident", "microphones:\n  - [0, 0, 0]\n  - [0.1, 0, 0]\n  - [0.05, 0.05, 0]\n  - [0.1, 0.0005, 0]\n",
     "microphones 1 and 3 (counting from 0) are 0.50 mm apart, closer than 1 mm: one position written twice? "
     "give each microphone its own position"),
    ("duplicate", "microphones:\n  - position: [0.1, 0.2, 0.3]\n  - position: [0.1, 0.2, 0.3]\n",
     "microphones 0 and 1 (counting from 0) are 0.00 mm apart, closer than 1 mm: one position written twice? "
     "give each microphone its own position"),
    ("quoted", "microphones:\n  - [0, 0, 0]\n  - ['0.1', 0, 0]\n",
     "microphone 1 (counting from 0): x = '0.1' is not a number in metres (a number in quotes is a string: "
     "remove the quotes)"),
    ("unit", "microphones:\n  - [0, 0, 0]\n  - [0, 5cm, 0]\n",
     "microphone 1 (counting from 0): y = '5cm' is not a number in metres (write a plain number, e.g. 0.05 or "
     "5e-2, without a unit)"),
    ("bool", "microphones:\n  - [0, 0, yes]\n  - [0, 0, 1]\n",
     "microphone 0 (counting from 0): z = True is not a number in metres"),
    ("two-values", "microphones:\n  - [0, 0]\n  - [0, 0, 1]\n",
     "microphone 0 (counting from 0) must be [x, y, z] in metres, got [0, 0]"),
    ("nested", "microphones:\n  - [0, 0, 0]\n  - [[0], 0, 1]\n",
     "microphone 1 (counting from 0): x = [0] is not a number in metres"),
    ("huge", "microphones:\n  - [0, 0, 0]\n  - [45.7e3, 0, 0]\n",
     "microphone 1 (counting from 0): x = 45700 is beyond ±1000 m; positions are in metres (divide millimetres "
     "by 1000)"),
    ("huge-int", "microphones:\n  - [0, 0, 0]\n  - [" + "9" * 400 + ", 0, 0]\n",
     "microphone 1 (counting from 0): x = a 400-digit number is beyond ±1000 m; positions are in metres (divide "
     "millimetres by 1000)"),
    ("one-mic", "microphones:\n  - [0, 0, 0]\n", "an array needs at least 2 microphones, found 1"),
    ("no-mics", "microphones: []\n", "an array needs at least 2 microphones, found 0"),
    ("empty", "", f"the file is empty; {NEED}"),
    ("comments-only", "# an array\n", f"the file is empty; {NEED}"),
    ("a-list", "- [0, 0, 0]\n- [1, 0, 0]\n", f"holds a list; {NEED}"),
    ("a-string", "cube8\n", f"holds a string; {NEED}"),
    ("no-key", "name: x\nmics: []\n", f"no 'microphones:' key (keys: name, mics); {NEED}"),
    ("mics-mapping", "microphones: {a: [0, 0, 0]}\n", "'microphones:' is a mapping; it must be a list of [x, y, z] "
     "in metres"),
    ("no-position", "microphones:\n  - {pos: [0, 0, 0]}\n  - {position: [0, 0, 1]}\n",
     "microphone 0 (counting from 0) is a mapping without 'position: [x, y, z]' (keys: pos)"),
]


@pytest.fixture
def here(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("text,said", [f[1:] for f in FILES], ids=[f[0] for f in FILES])
def test_bad_array_file(here, text, said):
    (here / "arr.yaml").write_text(text)
    with pytest.raises(ValueError) as exc:
        MicArray.load("arr.yaml")
    assert str(exc.value) == f"arr.yaml: {said}"
    with pytest.raises(ParamError) as exc:  # as a block parameter: the same words
        MicArray.from_param("arr.yaml")
    assert str(exc.value) == f"arr.yaml: {said}"


def test_yaml_syntax_error_names_line_and_column(here):
    (here / "arr.yaml").write_text("microphones:\n  - [0, 0, 0\n")
    with pytest.raises(ValueError, match=r"^arr\.yaml:3:1: not valid YAML \(expected ',' or '\]', but got "
                                         r"'<stream end>'\); check indentation, colons and brackets there$"):
        MicArray.load("arr.yaml")


def test_non_utf8_array_file(here):
    (here / "arr.yaml").write_bytes("name: café\nmicrophones: []\n".encode("latin-1"))
    with pytest.raises(ValueError) as exc:
        MicArray.load("arr.yaml")
    assert str(exc.value) == "arr.yaml:1:10: not UTF-8 text (byte 0xE9 at line 1, column 10); save the file as UTF-8"


@pytest.mark.parametrize("what,said", [
    ("folder", "arrays is a folder, not an array file; it holds a.yaml: give one of them, e.g. arrays/a.yaml"),
    ("audio", "rec.wav is an audio file (WAV), not an array file; give the array's geometry file "
              "(hardware/arrays/NAME.yaml), and the audio file as the graph's input"),
])
def test_an_array_path_that_is_not_an_array_file(here, what, said):
    (here / "arrays").mkdir()
    (here / "arrays" / "a.yaml").write_text("microphones: [[0, 0, 0], [0, 0, 1]]\n")
    (here / "rec.wav").write_bytes(b"RIFF\x00\x00\x00\x00WAVE")
    with pytest.raises(ParamError) as exc:
        MicArray.from_param("arrays" if what == "folder" else "rec.wav")
    assert str(exc.value) == said


def test_yaml_12_numbers_are_numbers(here):
    (here / "arr.yaml").write_text("microphones:\n  - [1e-1, 0, 0]\n  - [-1E-1, 0, 0]\n  - [0, 5e-2, -2e+1]\n"
                                   "  - [.5e-1, 1.0e-1, 0]\n")
    got = MicArray.load("arr.yaml").positions
    np.testing.assert_array_equal(got, [[0.1, 0, 0], [-0.1, 0, 0], [0, 0.05, -20.0], [0.05, 0.1, 0]])


@pytest.mark.parametrize("value,said", [
    ([[0, 0, 0], [float("nan"), 0, 0]], "inline positions: microphone 1 (counting from 0): x = nan is not a finite "
                                         "number; give its position in metres"),
    ([[0, 0, 0], [0, 0, 0]], "inline positions: microphones 0 and 1 (counting from 0) are 0.00 mm apart, closer than "
                             "1 mm: one position written twice? give each microphone its own position"),
    ([[0, 0, 0], ["a", 0, 0]], "inline positions: microphone 1 (counting from 0): x = 'a' is not a number in metres "
                               "(write a plain number, e.g. 0.05 or 5e-2, without a unit)"),
    ([[0, 0, 0]], "inline positions: an array needs at least 2 microphones, found 1"),
    ([0, 0, 0], "inline positions: microphone 0 (counting from 0) must be [x, y, z] in metres, got 0"),
    (5, "needs an array file path or a list of positions, got 5"),
])
def test_bad_inline_positions(value, said):
    with pytest.raises(ParamError) as exc:
        MicArray.from_param(value)
    assert str(exc.value) == said


def _graph(folder: Path, array: str) -> Path:
    path = folder / "g.yaml"
    (folder / "in.raw").write_bytes(bytes(400))
    path.write_text("flowears: 1\nblocks:\n  src: {type: io.FileSource, path: in.raw, format: raw, channels: 2, "
                    "sample_rate: 16e3,\n"
                    f"        array: {array}}}\n  out: {{type: io.WavSink, path: out.wav}}\nconnect:\n  - src -> out\n")
    return path


@pytest.mark.parametrize("array,file_text,said", [
    ("arr.yaml", FILES[0][1], f"arr.yaml: {FILES[0][2]}"),
    ("arr.yaml", FILES[2][1], f"arr.yaml: {FILES[2][2]}"),
    ("[[0, 0, 0], [0, 0, .nan]]", None, "inline positions: microphone 1 (counting from 0): z = nan is not a finite "
                                          "number; give its position in metres"),
    ("[[0, 0, 0], [0, 0, 0.0001]]", None, "inline positions: microphones 0 and 1 (counting from 0) are 0.10 mm "
                                          "apart, closer than 1 mm: one position written twice? give each microphone "
                                          "its own position"),
], ids=["nan-file", "coincident-file", "nan-inline", "coincident-inline"])
def test_flowears_check_points_at_the_array_parameter(here, capsys, array, file_text, said):
    if file_text is not None:
        (here / "arr.yaml").write_text(file_text)
    graph = _graph(here, array)
    assert main(["check", str(graph)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"g.yaml:4:9: error: block 'src' (io.FileSource): parameter 'array' {said}\n"
                          f"    hint: array: MicArray — "), err
    assert "Traceback" not in err and "internal error" not in err
    (d,) = api.check(graph)
    assert (d.pos.line, d.pos.col) == (4, 9)


def test_flowears_check_accepts_yaml_12_numbers_in_an_array_file(here, capsys):
    (here / "arr.yaml").write_text("microphones:\n  - [1e-1, 0, 0]\n  - [-1e-1, 0, 0]\n")
    graph = _graph(here, "arr.yaml")
    assert main(["check", str(graph)]) == 0, capsys.readouterr().err
