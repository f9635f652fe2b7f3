"""Graph files that cannot be read as graphs: wrong encoding, control characters, folders, audio files, missing.

Each case runs ``flowears check`` (or ``run``) through the real command line and asserts the exact output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from flowears import api
from flowears.cli import main
from flowears.yamlpos import load_yaml, parse_scalar

GOOD = "flowears: 1\nblocks:\n  src: {type: io.FileSource, path: in.wav, hop: 128}\n" \
       "  out: {type: io.WavSink, path: out.wav}\nconnect:\n  - src -> out\n"


@pytest.fixture
def here(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    sf.write(tmp_path / "in.wav", np.zeros((1600, 2), np.float32), 16000)
    return tmp_path


def check(capsys, *argv: str) -> tuple[int, str]:
    code = main(["check", *argv])
    out = capsys.readouterr()
    return code, out.err + out.out


CASES = [  # id, file name, bytes, exact stderr
    ("latin1-comment", "g.yaml", "flowears: 1\n# café\n".encode("latin-1"),
     "g.yaml:2:6: error: not UTF-8 text (byte 0xE9 at line 2, column 6)\n    hint: save the file as UTF-8\n"),
    ("latin1-after-utf8", "g.yaml", "flowears: 1\ndoc: ünïcode ".encode() + "naïve\n".encode("latin-1"),
     "g.yaml:2:16: error: not UTF-8 text (byte 0xEF at line 2, column 16)\n    hint: save the file as UTF-8\n"),
    ("cp1252-quote", "g.yaml", b"flowears: 1\nblocks:\n  src: {type: io.FileSource, path: \x93in.wav\x94}\n",
     "g.yaml:3:36: error: not UTF-8 text (byte 0x93 at line 3, column 36)\n    hint: save the file as UTF-8\n"),
    ("utf16", "g.yaml", GOOD.encode("utf-16"),
     "g.yaml:1:1: error: UTF-16 text, not UTF-8\n    hint: save the file as UTF-8\n"),
    ("nul-byte", "g.yaml", b"flowears: 1\n# a\x00b\n",
     "g.yaml:2:4: error: control character 0x00 is not allowed in YAML text\n"
     "    hint: is this a binary file? a graph file is text; remove the character\n"),
    ("bell-in-value", "g.yaml", b"flowears: 1\ndoc: \"a\x07\"\n",
     "g.yaml:2:8: error: control character 0x07 is not allowed in YAML text\n"
     "    hint: is this a binary file? a graph file is text; remove the character\n"),
    ("audio-file", "rec.wav", b"RIFF\x24\x00\x00\x00WAVEfmt ",
     "error: rec.wav is an audio file (WAV), not a graph file\n"
     "    hint: an audio file is the input of a graph: flowears run GRAPH -a input=rec.wav\n"),
    ("flac-file", "rec.flac", b"fLaC\x00\x00\x00\x22",
     "error: rec.flac is an audio file (FLAC), not a graph file\n"
     "    hint: an audio file is the input of a graph: flowears run GRAPH -a input=rec.flac\n"),
]


@pytest.mark.parametrize("name,data,want", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_unreadable_graph_file(here, capsys, name, data, want):
    (here / name).write_bytes(data)
    assert check(capsys, name) == (2, want)
    (d,) = api.check(here / name)
    assert d.pos is None or d.pos.file == name


def test_a_bom_is_accepted(here, capsys):
    (here / "g.yaml").write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert check(capsys, "g.yaml") == (0, "g.yaml: ok (2 blocks, 1 connections)\n")


def test_a_folder_of_graphs(here, capsys):
    (here / "graphs").mkdir()
    for name in ("b.yaml", "a.yml", "notes.txt"):
        (here / "graphs" / name).write_text("flowears: 1\n")
    assert check(capsys, "graphs") == (2, "error: graphs is a folder, not a graph file\n"
                                          "    hint: it holds a.yml, b.yaml: give one of them, e.g. graphs/a.yml\n")


def test_an_empty_folder(here, capsys):
    (here / "empty").mkdir()
    assert check(capsys, "empty") == (2, "error: empty is a folder, not a graph file\n"
                                         "    hint: it holds no .yaml or .yml file\n")


@pytest.mark.parametrize("given,want", [
    ("passtrough.yaml", "error: cannot read graph file passtrough.yaml: No such file or directory\n"
                        "    hint: did you mean 'passthrough.yaml'?\n"),
    ("nothing_alike.yaml", "error: cannot read graph file nothing_alike.yaml: No such file or directory\n"),
    ("sub/x.yaml", "error: cannot read graph file sub/x.yaml: No such file or directory\n"),
], ids=["typo", "no-match", "no-folder"])
def test_a_missing_graph_file(here, capsys, given, want):
    (here / "passthrough.yaml").write_text(GOOD)
    assert check(capsys, given) == (2, want)


def test_run_says_the_same_and_writes_nothing(here, capsys):
    (here / "g.yaml").write_bytes("flowears: 1\n# café\n".encode("latin-1"))
    assert main(["run", "g.yaml", "-o", "o"]) == 2
    assert "g.yaml:2:6: error: not UTF-8 text (byte 0xE9 at line 2, column 6)" in capsys.readouterr().err
    assert not (here / "o").exists()


def test_a_subgraph_not_utf8_names_its_file_and_the_include(here, capsys):
    (here / "lib.yaml").write_bytes("flowears: 1\n# réglage\n".encode("latin-1"))
    (here / "g.yaml").write_text("flowears: 1\nblocks:\n  sub: {type: lib.yaml}\n")
    code, err = check(capsys, "g.yaml")
    assert code == 2
    assert err.startswith("lib.yaml:2:4: error: not UTF-8 text (byte 0xE9 at line 2, column 4)\n"
                          "    hint: save the file as UTF-8\n    included from g.yaml:3:15\n")


def test_a_subgraph_that_is_a_folder(here, capsys):
    (here / "lib.yaml").mkdir()
    (here / "g.yaml").write_text("flowears: 1\nblocks:\n  sub: {type: lib.yaml}\n")
    code, err = check(capsys, "g.yaml")
    assert code == 2
    assert err.startswith("g.yaml:3:15: error: lib.yaml is a folder, not a graph file\n"), err


# ------------------------------------------------------------------------------------- YAML 1.2 numbers
@pytest.mark.parametrize("text,value", [("1e6", 1e6), ("1E-3", 1e-3), ("-2e+1", -20.0), (".5e1", 5.0),
                                        ("1.5e3", 1500.0), ("1.0e+6", 1e6), ("12", 12), ("1e", "1e"),
                                        ("e3", "e3"), ("1e3.wav", "1e3.wav")])
def test_yaml_12_floats_are_numbers_in_graph_files_and_on_the_command_line(text, value):
    got = load_yaml(f"x: {text}\n", "g.yaml")["x"]
    assert got == value and type(got) is type(value)
    assert parse_scalar(text) == value


def test_the_global_safe_loader_is_left_alone():
    import yaml

    assert yaml.safe_load("1e6") == "1e6"


def test_a_graph_with_yaml_12_floats_runs(here, capsys):
    (here / "g.yaml").write_text(GOOD.replace("hop: 128", "hop: 128, duration: 5e-2"))
    assert main(["run", "g.yaml", "-o", "o", "--set", "out.subtype=FLOAT"]) == 0, capsys.readouterr().err
    assert sf.info(str(here / "o" / "out.wav")).frames >= 800
    assert main(["run", "g.yaml", "-o", "o2", "--set", "src.duration=2E-2"]) == 0
    assert json_duration(here / "o2") == pytest.approx(0.02, abs=128 / 16000)


def json_duration(folder: Path) -> float:
    import json

    return json.loads((folder / "run.json").read_text())["duration"]


def test_the_installed_command_says_it_without_a_traceback(here):
    import os
    import subprocess
    import sys

    (here / "g.yaml").write_bytes("flowears: 1\n# café\n".encode("latin-1"))
    proc = subprocess.run([sys.executable, "-m", "flowears.cli", "check", "g.yaml"], capture_output=True, text=True,
                          cwd=here, env={**os.environ, "PYTHONWARNINGS": "ignore"}, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr == "g.yaml:2:6: error: not UTF-8 text (byte 0xE9 at line 2, column 6)\n" \
                          "    hint: save the file as UTF-8\n"
