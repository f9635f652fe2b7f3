"""Graph-level regression tests of graphs/manyears.yaml: separated and post-filtered audio (issue 4).

The static scene of the paper, simulated (cached), run through the whole graph, and scored by
``flowears eval`` with tracks from the graph itself (not oracle directions).  Floors from issue 4:
the better of ManyEars C and ODAS was SIR gain 9.6 dB, STOI 0.78 and WER 48 %.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from flowears.evaluate.regression import require, run_scene

ROOT = Path(__file__).resolve().parents[2]
GRAPH = ROOT / "graphs" / "manyears.yaml"


@pytest.fixture(scope="module")
def static_metrics(tmp_path_factory):
    pytest.importorskip("pystoi")
    return run_scene(GRAPH, ROOT / "tests" / "scenes" / "static.yaml", workdir=tmp_path_factory.mktemp("sep"),
                     wer=True)


def test_separated_sir_gain_over_the_reference_microphone(static_metrics):
    require(static_metrics, siri_reverb_db_min=10.0, worst_siri_reverb_db_min=8.0)


def test_post_filter_does_not_lower_intelligibility(static_metrics):
    s = static_metrics["summary"]
    assert s["post_stoi"] is not None and s["stoi"] is not None
    assert s["post_stoi"] >= s["stoi"] - 1e-3, (s["post_stoi"], s["stoi"])
    require(static_metrics, post_stoi_min=0.78)


def test_word_error_rate(static_metrics):
    if not static_metrics["summary"].get("wer") and "pocketsphinx" in " ".join(static_metrics.get("notes", [])):
        pytest.skip("pocketsphinx is not installed")
    s = static_metrics["summary"]
    measured = [v for v in (s.get("wer"), s.get("post_wer")) if v is not None]
    shown = {k: s.get(k) for k in ("wer", "post_wer", "mixture_wer", "dry_wer")}
    assert measured, f"no separated output was scored: {shown}"
    assert min(measured) < 0.45, shown


def test_each_sources_audio_starts_before_its_track(static_metrics):
    # sep.Preroll: the separated audio of an id starts up to 0.3 s before its first line in tracks.jsonl, and
    # the files stay aligned with the input (as long as the mixture)
    import json

    import soundfile as sf

    run_dir = Path(static_metrics["run_dir"])
    length = sf.info(Path(static_metrics["truth"]).parent / "mixture.wav").frames
    first: dict[int, float] = {}
    for line in (run_dir / "tracks.jsonl").read_text().splitlines():
        frame = json.loads(line)
        for src in frame["sources"]:
            first.setdefault(src["id"], frame["t"])
    checked = 0
    for tid, t in first.items():
        audio, rate = sf.read(run_dir / "separated" / f"source_{tid}.wav", dtype="float32")
        assert audio.shape[0] == length
        start = int((abs(audio) > 0).argmax()) / rate
        if t > 0.5:          # room for the whole pre-roll before the track
            assert t - 0.35 <= start <= t - 0.2, (tid, t, start)
            checked += 1
    assert checked, first
