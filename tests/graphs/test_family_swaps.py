"""Swapping a method is one line: each family member in graphs/manyears.yaml by changing only its ``type:``.

For every localizer, tracker and separator of the library, the standard graph's text is edited on that one
line (nothing else: every parameter line the graph gives the block stays), then checked and run on two
seconds of the demo.  A sibling that cannot use a shared parameter documents why (``flowears blocks``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import soundfile as sf

from flowears.cli import main
from flowears.testing import swap_type

ROOT = Path(__file__).resolve().parents[2]
GRAPH = ROOT / "graphs" / "manyears.yaml"

SWAPS = [  # (block id in the graph, type there now, the sibling swapped in, extra parameter lines or None)
    ("loc", "loc.SrpPhat", "loc.Music", None),
    ("loc", "loc.SrpPhat", "loc.Music", "method: gevd"),
    ("loc", "loc.SrpPhat", "loc.Music", "method: gsvd"),
    ("track", "track.Kalman", "track.ParticleFilter", None),
    ("sep", "sep.Gss", "sep.DelayAndSum", None),
    ("sep", "sep.Gss", "sep.Mvdr", None),
]


@pytest.mark.parametrize("block,old,new,extra", SWAPS,
                         ids=[f"{new}{'-' + extra.split()[-1] if extra else ''}" for _, _, new, extra in SWAPS])
def test_a_sibling_swaps_in_with_one_line(tmp_path, capsys, block, old, new, extra):
    graph = tmp_path / "manyears.yaml"
    text = GRAPH.read_text()
    assert f"  {block}:" in text and f"{{type: {old}" in text, f"the standard graph's {block} is not {old}"
    graph.write_text(swap_type(text, block, new, extra))
    assert main(["check", str(graph)]) == 0, capsys.readouterr().err
    out = tmp_path / "out"
    assert main(["run", str(graph), "-o", str(out), "--seconds", "2", "-q"]) == 0, capsys.readouterr().err
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "complete" and abs(run["duration"] - 2.0) < 0.02
    lines = (out / "tracks.jsonl").read_text().splitlines()
    assert len(lines) >= 2.0 * run["sample_rate"] / run["hop"] - 2
    tracked = {s["id"] for line in lines for s in json.loads(line)["sources"]}
    assert tracked, f"{new} tracked nothing on the demo"
    separated = sorted(p.name for p in (out / "separated").glob("source_*.wav"))
    assert separated and separated == sorted(p.name for p in (out / "postfiltered").glob("source_*.wav"))
    for name in separated:   # the post-filter after the separator wrote every source, as long as the run
        for folder in ("separated", "postfiltered"):
            assert sf.info(str(out / folder / name)).frames == round(run["duration"] * run["sample_rate"])
