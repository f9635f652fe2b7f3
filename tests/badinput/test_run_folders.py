"""Run folders never mix two runs, outputs never overwrite inputs, and bad options touch nothing.

Every case runs the real command line in this process (``flowears.cli.main``), asserts its exact message
and exit code, and checks that what was on disk before is still there, byte for byte.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from flowears.cli import main
from tests.conftest import write_noise

ROOT = Path(__file__).resolve().parents[2]
PASSTHROUGH = str(ROOT / "graphs" / "passthrough.yaml")


@pytest.fixture
def here(tmp_path, monkeypatch) -> Path:
    """A working folder with a short 2-channel recording ``in.wav``."""
    monkeypatch.chdir(tmp_path)
    write_noise(tmp_path / "in.wav", 0.3, channels=2, rate=16000)
    return tmp_path


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def run(capsys, *argv: str) -> tuple[int, str]:
    code = main(["run", *argv])
    return code, capsys.readouterr().err


def graph(folder: Path, sinks: str, name: str = "g.yaml") -> Path:
    """A graph: in.wav through the STFT and back to ``sinks`` (YAML lines of blocks fed by istft)."""
    text = textwrap.dedent("""\
        flowears: 1
        blocks:
          src:   {type: io.FileSource, path: in.wav, hop: 256}
          stft:  {type: dsp.Stft, frame: 512}
          istft: {type: dsp.Istft}
        """) + textwrap.indent(textwrap.dedent(sinks), "  ") + "connect:\n  - src -> stft -> istft\n"
    for line in textwrap.dedent(sinks).splitlines():
        text += f"  - istft -> {line.split(':')[0].strip()}\n"
    path = folder / name
    path.write_text(text)
    return path


def test_a_second_run_into_the_same_folder_is_refused_and_the_first_is_kept(here, capsys):
    assert run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q")[0] == 0
    (here / "o" / "eval.json").write_text("{}")        # what `flowears eval o` adds to the folder
    before = snapshot(here / "o")
    code, err = run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q")
    assert code == 2
    assert err == ("flowears: error: the output folder o holds an earlier run (eval.json, passthrough.wav, "
                   "run.json); give a new folder with -o, or add --overwrite to replace that run\n")
    assert snapshot(here / "o") == before


def test_overwrite_replaces_the_whole_earlier_run(here, capsys):
    assert run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q")[0] == 0
    (here / "o" / "separated").mkdir()
    (here / "o" / "separated" / "source_2.wav").write_bytes(b"an earlier run's file")
    (here / "o" / "eval.json").write_text("{}")
    assert run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q", "--overwrite")[0] == 0
    assert sorted(snapshot(here / "o")) == ["passthrough.wav", "run.json"]
    assert json.loads((here / "o" / "run.json").read_text())["status"] == "complete"


def test_overwrite_never_empties_a_folder_that_is_not_a_run(here, capsys):
    (here / "notes").mkdir()
    (here / "notes" / "thesis.tex").write_text("months of work")
    for extra in ([], ["--overwrite"]):
        code, err = run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "notes", "-q", *extra)
        assert code == 2
        assert err == ("flowears: error: the output folder notes is not empty and holds no flowears run "
                       "(thesis.tex); give a new or empty folder with -o\n")
    assert (here / "notes" / "thesis.tex").read_text() == "months of work"


def test_overwrite_never_deletes_an_input_kept_in_the_run_folder(here, capsys):
    assert run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q")[0] == 0
    (here / "in.wav").rename(here / "o" / "rec.wav")
    code, err = run(capsys, PASSTHROUGH, "-a", "input=o/rec.wav", "-o", "o", "-q", "--overwrite")
    assert code == 2
    assert err == (f"flowears: error: the output folder o holds the input of 'src' ({here / 'o' / 'rec.wav'}), "
                   f"and --overwrite empties it; keep inputs outside run folders, or choose another -o\n")
    assert (here / "o" / "rec.wav").is_file()


def test_an_output_over_the_input_is_refused_by_run_and_check(here, capsys):
    before = (here / "in.wav").read_bytes()
    g = graph(here, f"out: {{type: io.WavSink, path: {here / 'in.wav'}}}\n")
    code, err = run(capsys, str(g), "-o", "o", "-q", "--overwrite")
    assert code == 2
    assert err == (f"flowears: error: out.path ({here / 'in.wav'}) is the input of 'src'; writing it would "
                   f"destroy the file being read — write the output elsewhere\n")
    assert (here / "in.wav").read_bytes() == before and not (here / "o").exists()
    assert main(["check", str(g)]) == 2
    assert capsys.readouterr().err == (f"g.yaml:6:27: error: out.path ({here / 'in.wav'}) is the input of "
                                       f"'src'; writing it would destroy the file being read — write the output "
                                       f"elsewhere\n")


def test_a_sink_folder_holding_the_input_is_refused(here, capsys):
    (here / "rec").mkdir()
    write_noise(here / "rec" / "in.wav", 0.3, channels=8, rate=16000)
    argv = [str(ROOT / "graphs" / "manyears.yaml"), "-a", "input=rec/in.wav", "--set", f"separated.dir={here}"]
    assert main(["check", *argv]) == 2
    err = capsys.readouterr().err
    assert err == (f"<command line>:1:1: error: separated.dir ({here}) holds the input of "
                   f"'src'; writing it would destroy the file being read — write the output elsewhere\n")
    code, err = run(capsys, *argv, "-o", "o")
    assert code == 2 and err.startswith(f"flowears: error: separated.dir ({here}) holds the input of 'src'")
    assert not (here / "o").exists()


def test_the_graph_file_itself_is_never_an_output(here, capsys):
    g = here / "g.yaml"
    g.write_text(textwrap.dedent(f"""\
        flowears: 1
        blocks:
          src: {{type: io.FileSource, path: in.wav}}
          log: {{type: io.JsonlSink, path: {g}}}
        connect:
          - src -> log
        """))
    before = g.read_bytes()
    code, err = run(capsys, str(g), "-o", "o", "-q")
    assert code == 2
    assert err == (f"flowears: error: log.path ({g}) is the graph file; writing it would destroy the file "
                   f"being read — write the output elsewhere\n")
    assert g.read_bytes() == before


def test_an_existing_output_outside_the_run_folder_needs_overwrite(here, capsys):
    target = here / "elsewhere.wav"
    target.write_bytes(b"keep me")
    g = graph(here, f"out: {{type: io.WavSink, path: {target}}}\n")
    code, err = run(capsys, str(g), "-o", "o", "-q")
    assert code == 2
    assert err == (f"flowears: error: out.path ({target}) exists already; add --overwrite to replace it, or "
                   f"write elsewhere\n")
    assert target.read_bytes() == b"keep me"
    assert run(capsys, str(g), "-o", "o", "-q", "--overwrite")[0] == 0
    assert sf.info(str(target)).frames > 0


def test_the_output_folder_must_not_be_a_file(here, capsys):
    (here / "o").write_text("a file")
    code, err = run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q")
    assert code == 2
    assert err.startswith("flowears: error: the output folder o is a file; give a folder with -o\n")
    assert (here / "o").read_text() == "a file"


@pytest.mark.parametrize("seconds", ["-1", "0", "-0.5"])
def test_seconds_at_or_below_zero_is_refused_before_anything_is_touched(here, capsys, seconds):
    assert run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q")[0] == 0
    before = snapshot(here / "o")
    code, err = run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "-q", "--overwrite", "--seconds", seconds)
    assert code == 2
    assert err == (f"flowears: error: --seconds {float(seconds):g}: give a duration above 0 seconds, or leave "
                   f"it out to run the whole input\n")
    assert snapshot(here / "o") == before


@pytest.mark.parametrize("option,value,message", [
    ("--batch", "0", "argument --batch: needs a number of at least 1, got 0"),
    ("--batch", "-3", "argument --batch: needs a number of at least 1, got -3"),
    ("--batch", "many", "argument --batch: needs a whole number, got 'many'"),
    ("--processes", "0", "argument --processes: needs a number of at least 1, got 0"),
    ("--seconds", "soon", "argument --seconds: invalid float value: 'soon'"),
])
def test_bad_numbers_on_the_command_line(here, capsys, option, value, message):
    with pytest.raises(SystemExit) as exc:
        main(["run", PASSTHROUGH, "-a", "input=in.wav", "-o", "o", option, value])
    assert exc.value.code == 2
    assert capsys.readouterr().err.endswith(f"flowears run: error: {message}\n")
    assert not (here / "o").exists()


@pytest.mark.parametrize("sink,message", [
    ("out: {type: io.WavSink, path: /proc/version/x.wav}",
     "block 'out': cannot create /proc/version/x.wav: /proc/version is a file, not a folder"),
    ("out: {type: io.JsonlSink, path: .}", "block 'out': path names the output folder itself (o); give a file name"),
    ("out: {type: io.JsonlSink, path: sub}", "block 'out': {cwd}/o/sub is a folder; path names a file"),
    ("out: {type: io.WavSink, path: /dev/null/a/b.wav}",
     "block 'out': cannot create /dev/null/a/b.wav: /dev/null is a file, not a folder"),
])
def test_check_reports_outputs_that_cannot_be_written(here, capsys, sink, message):
    (here / "o" / "sub").mkdir(parents=True)
    g = graph(here, sink + "\n")
    assert main(["check", "g.yaml", "-o", "o"]) == 2
    col = 3 + sink.index("path: ")   # the parameter's key
    assert capsys.readouterr().err == (f"g.yaml:6:{col}: error: {message.format(cwd=here)}\n"
                                       f"    hint: give a path in a folder you can write, or another output "
                                       f"folder with -o\n")
    assert g.is_file()


def test_a_tap_file_over_the_input_is_refused(here, capsys):
    before = (here / "in.wav").read_bytes()
    code, err = run(capsys, PASSTHROUGH, "-a", "input=in.wav", "-o", "o", "--tap", "stft.spectra",
                    "--tap-file", "in.wav")
    assert code == 2
    assert err == (f"flowears: error: (run).--tap-file ({here / 'in.wav'}) is the input of 'src'; writing it "
                   f"would destroy the file being read — write the output elsewhere\n")
    assert (here / "in.wav").read_bytes() == before


def test_run_json_records_repaired_samples_and_input_warnings(here, capsys):
    x, rate = sf.read(here / "in.wav", dtype="float32")
    x[100, 1] = float("nan")
    x[200:202, 0] = float("inf")
    sf.write(str(here / "bad.wav"), x, rate, subtype="FLOAT")
    with open(here / "bad.wav", "r+b") as f:       # an interrupted recording: the last 0.1 s never written
        f.truncate((here / "bad.wav").stat().st_size - int(0.1 * rate) * 2 * 4)
    (here / "g.yaml").write_text(textwrap.dedent("""\
        flowears: 1
        blocks:
          src: {type: io.FileSource, path: bad.wav, hop: 128, nonfinite: zero}
          out: {type: io.WavSink, path: out.wav}
        connect:
          - src -> out
        """))
    assert run(capsys, "g.yaml", "-o", "o", "-q")[0] == 0
    info = json.loads((here / "o" / "run.json").read_text())
    assert info["status"] == "complete" and info["repaired_samples"] == {"src": 3}
    assert len(info["warnings"]) == 1 and "truncated" in info["warnings"][0]
    y, _ = sf.read(here / "o" / "out.wav", dtype="float32")
    assert y.shape == (x.shape[0] - int(0.1 * rate), 2) and y[100, 1] == 0 and (y[200:202, 0] == 0).all()


@pytest.mark.parametrize("processes", ["1", "2"])
def test_outputs_end_with_the_input_not_with_its_padded_last_hop(here, capsys, processes):
    x = (np.random.default_rng(3).standard_normal((8000 + 37, 2)) * 0.1).astype(np.float32)
    sf.write(str(here / "odd.wav"), x, 16000, subtype="FLOAT")
    argv = [PASSTHROUGH, "-a", "input=odd.wav", "-a", "frame=512", "-o", "o", "-q", "--processes", processes]
    assert run(capsys, *argv)[0] == 0
    y, _ = sf.read(here / "o" / "passthrough.wav", dtype="float32")
    assert y.shape == x.shape
    np.testing.assert_allclose(y[512:-512], x[512:-512], atol=1e-5)
