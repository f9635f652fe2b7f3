"""Overlay files: what the monitor saves, applied by flowears run and understood by flowears check."""

from __future__ import annotations

import json
import socket

import pytest

from flowears.cli import main
from flowears.monitor.overlay import OverlayError, overlay_text, read_overlay, write_overlay
from tests.conftest import ROOT

MANYEARS = str(ROOT / "graphs" / "manyears.yaml")


def test_an_overlay_reads_back_what_was_written(tmp_path):
    path = write_overlay(tmp_path / "tuned.yaml", {"sep.mu": 0.08, "loc.probabilities": (0.4, 0.2, 0.05)},
                         "graphs/manyears.yaml")
    sets, positions = read_overlay(path)
    assert sets == {"loc.probabilities": [0.4, 0.2, 0.05], "sep.mu": 0.08}
    lines = path.read_text().splitlines()
    assert lines[positions["sep.mu"].line - 1].strip() == "sep.mu: 0.08"


def test_a_malformed_overlay_is_reported_at_its_lines(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("flowears: 1\nsett: {}\nset:\n  loce_t: 2\n")
    with pytest.raises(OverlayError) as exc:
        read_overlay(path)
    text = exc.value.format()
    assert f"{path}:2:1: error: unknown key 'sett' in an overlay" in text and "did you mean 'set'?" in text
    assert f"{path}:4:3: error: 'loce_t': write block.param: value" in text
    with pytest.raises(OverlayError, match="overlay file"):
        read_overlay(tmp_path / "missing.yaml")


def test_flowears_check_reports_a_bad_value_at_its_line_in_the_overlay(tmp_path, capsys):
    path = tmp_path / "tuned.yaml"
    path.write_text(overlay_text({"sep.mu": 0.05, "sep.j1_weight": 10.0, "lok.e_t": 0.002}))
    assert main(["check", MANYEARS, "--overlay", str(path)]) == 2
    err = capsys.readouterr().err
    lines = path.read_text().splitlines()
    j1 = next(i for i, line in enumerate(lines, 1) if "j1_weight" in line)
    lok = next(i for i, line in enumerate(lines, 1) if "lok.e_t" in line)
    assert f"{path}:{j1}:" in err and "times mu must be at most 0.375" in err
    assert f"{path}:{lok}:" in err and "lok.e_t: no block 'lok'" in err and "did you mean 'loc'?" in err
    path.write_text(overlay_text({"sep.mu": 0.08}))
    assert main(["check", MANYEARS, "--overlay", str(path)]) == 0


def test_flowears_run_applies_an_overlay_and_set_wins_over_it(tmp_path):
    path = write_overlay(tmp_path / "tuned.yaml", {"loc.e_t": 0.002, "sep.mu": 0.08})
    out = tmp_path / "run"
    assert main(["run", MANYEARS, "-o", str(out), "-q", "--seconds", "0.5", "--overlay", str(path),
                 "--set", "sep.mu=0.09"]) == 0
    info = json.loads((out / "run.json").read_text())
    assert info["sets"] == {"loc.e_t": "0.002", "sep.mu": "0.09"} and info["overlay"] == str(path)


def test_monitor_options_that_cannot_work_are_refused_before_anything_runs(tmp_path, capsys):
    assert main(["run", MANYEARS, "-o", str(tmp_path / "a"), "--monitor", "0", "--processes", "2"]) == 2
    assert "--monitor runs the graph in one process" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", MANYEARS, "--monitor", "host:port"])
    assert "needs [HOST:]PORT" in capsys.readouterr().err
    assert main(["monitor", str(tmp_path)]) == 2
    assert "no run.json" in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["run", MANYEARS, "-o", str(tmp_path / "b"), "--monitor", str(port)]) == 2
    assert f"--monitor 127.0.0.1:{port}: " in capsys.readouterr().err
    assert not (tmp_path / "b").exists()      # refused before the run folder was made
