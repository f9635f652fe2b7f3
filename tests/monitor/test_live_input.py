"""The monitor on a live input: a sound card (PortAudio's JACK host API on a dummy JACK server), 3 s."""

from __future__ import annotations

import json
import os

from tests.conftest import ROOT
from tests.live.live_support import _require, jack_env, start_jackd, stop_jackd
from tests.monitor.conftest import Served


def test_the_page_of_a_live_run_shows_the_live_report(chromium, tmp_path, screenshots):
    _require(jack=True)
    name = f"flowears-monitor-{os.getpid()}"
    jackd = start_jackd(name)
    try:
        env = jack_env(name)
        out = tmp_path / "run"
        served = Served(["run", "graphs/manyears.yaml", "-a", "input=profile:jack_dummy8", "--set", "src.duration=3",
                         "-o", str(out), "--monitor", "0", "-q"], ROOT, env=env)
        try:
            page = chromium.new_page(viewport={"width": 1280, "height": 900})
            page.goto(served.url)
            # the live report's figures, as the run computes them: real-time factor, latency, the card's counts
            page.wait_for_function("document.getElementById('status').textContent.includes('overflows')",
                                   timeout=5000)
            status = page.locator("#status").text_content()
            assert "latency" in status and "underflows" in status and "paced" not in status
            state = page.evaluate("window.flowears.state")
            assert state["info"]["input"] == "profile:jack_dummy8" and state["info"]["mode"] == "live"
            page.screenshot(path=str(screenshots / "live-input.png"))
            assert served.wait(30) == 0, "".join(served.lines)
            page.wait_for_function("document.getElementById('mode').textContent === 'complete'", timeout=5000)
            page.close()
        finally:
            served.stop()
        info = json.loads((out / "run.json").read_text())
        assert info["status"] == "complete" and info["live"]["audio_seconds"] > 2.9
    finally:
        stop_jackd(jackd)
