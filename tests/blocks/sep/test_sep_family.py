"""Every separator swaps into the standard graph by changing only the ``type:`` of its ``sep`` line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
GRAPH = ROOT / "graphs" / "manyears.yaml"
SEP_LINE = re.compile(r"^(  sep: +\{type: )sep\.Gss([,}])", re.M)


def swapped(tmp_path: Path, block_type: str) -> Path:
    """graphs/manyears.yaml with ``block_type`` on its sep line, every other line as it is."""
    text = GRAPH.read_text()
    assert len(SEP_LINE.findall(text)) == 1, "the standard graph's sep line is not {type: sep.Gss, ...}"
    new = SEP_LINE.sub(lambda m: m.group(1) + block_type + m.group(2), text)
    assert sum(a != b for a, b in zip(text.splitlines(), new.splitlines())) == (block_type != "sep.Gss")
    path = tmp_path / f"manyears_{block_type.split('.')[1].lower()}.yaml"
    path.write_text(new)
    return path


def flowears(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flowears.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.parametrize("block_type", ["sep.Gss", "sep.Mvdr", "sep.DelayAndSum"])
def test_each_separator_is_a_one_line_swap_that_checks_and_runs(tmp_path, block_type):
    graph = swapped(tmp_path, block_type)
    check = flowears("check", str(graph), cwd=ROOT)
    assert check.returncode == 0, check.stdout + check.stderr
    run = flowears("run", str(graph), "--seconds", "2", "--processes", "1", "-q", "-o", str(tmp_path / "out"),
                   cwd=ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    wavs = sorted((tmp_path / "out" / "postfiltered").glob("source_*.wav"))
    assert wavs, info                                    # the post-filter after the separator wrote its sources
    assert sorted(p.name for p in (tmp_path / "out" / "separated").glob("source_*.wav")) == [p.name for p in wavs]
