"""The live report's arithmetic, one process and pipeline stages (no sound card needed)."""

from __future__ import annotations

import io

import pytest

from flowears.progress import LiveMonitor

HOP = 512
RATE = 48000.0
HOP_S = HOP / RATE


def _monitor(stages: int = 1, hint: str = "") -> tuple[LiveMonitor, io.StringIO]:
    out = io.StringIO()
    return LiveMonitor(out, HOP, RATE, every=30.0, stages=stages, hint=hint), out


def test_one_process_figures():
    m, _ = _monitor()
    for _ in range(100):
        m.hop_done(1, 0.4 * HOP_S, 0.0, [])
    st = m.stats([])
    assert st["audio_seconds"] == pytest.approx(100 * HOP_S)
    assert st["real_time_factor"] == pytest.approx(0.4)
    assert st["processing_ms_median"] == pytest.approx(0.4 * HOP_S * 1e3)
    assert st["hops_over_budget"] == 0 and st["latency_ms"] == pytest.approx(0.4 * HOP_S * 1e3)
    assert "stages_processing_ms_median" not in st


def test_stages_report_the_busiest_and_add_up_the_latency():
    m, _ = _monitor(stages=2)
    for _ in range(50):
        m.hop_done(2, 2 * 0.3 * HOP_S, 0.0, [], stage=0)   # a batch of two hops in the first stage
        m.hop_done(2, 2 * 0.6 * HOP_S, 0.0, [], stage=1)
    st = m.stats([])
    assert st["audio_seconds"] == pytest.approx(100 * HOP_S)   # the audio is counted once, where it is read
    assert st["real_time_factor"] == pytest.approx(0.6)       # what limits the pipeline: its busiest stage
    assert st["processing_ms_median"] == pytest.approx(0.6 * HOP_S * 1e3)
    assert st["stages_processing_ms_median"] == pytest.approx([0.3 * HOP_S * 1e3, 0.6 * HOP_S * 1e3])
    assert st["latency_ms"] == pytest.approx(0.9 * HOP_S * 1e3)  # a hop goes through both, one after the other
    assert "(stages " in m.line([])


def test_a_stage_over_budget_is_named_with_the_way_out():
    m, out = _monitor(stages=2, hint="; try this")
    m.hop_done(1, 0.5 * HOP_S, 0.0, [], stage=0)
    m.hop_done(1, 1.5 * HOP_S, 0.0, [], stage=1)
    st = m.stats([])
    assert st["hops_over_budget"] == 1
    assert st["warnings"] and "falling behind in pipeline stage 2" in st["warnings"][0]
    assert st["warnings"][0].endswith("; try this") and "falling behind" in out.getvalue()
    one, _ = _monitor()
    one.hop_done(1, 1.5 * HOP_S, 0.0, [])
    assert "falling behind:" in one.stats([])["warnings"][0]   # one process: no stage to name
