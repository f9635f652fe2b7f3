"""A paced demo run with the monitor, a finished run's replay, and headless Chromium driven by Playwright.

The browser is the system's Chromium (``apt-get install chromium``; Playwright never downloads one).
Without it, or without the playwright package, the browser tests skip, unless FLOWEARS_REQUIRE_BROWSER=1
(CI) makes that a failure.  Screenshots go to FLOWEARS_SCREENSHOTS when set, else to a temporary folder.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT

URL = re.compile(r"monitor: (http://\S+)")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--autoplay-policy=no-user-gesture-required"]


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _need_browser() -> str:
    why = ""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        why = "the playwright package is not installed (pip install -e '.[test]')"
    path = chromium_path()
    if path is None and not why:
        why = "no system Chromium (apt-get install chromium)"
    if why:
        if os.environ.get("FLOWEARS_REQUIRE_BROWSER"):
            pytest.fail(f"FLOWEARS_REQUIRE_BROWSER is set but {why}")
        pytest.skip(why)
    return path


class Served:
    """A flowears process serving the monitor: its URL, output lines, and how to wait for it."""

    def __init__(self, argv: list[str], cwd: Path, env: dict | None = None) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "flowears.cli", *argv], cwd=cwd, text=True, env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self.lines: list[str] = []
        self.url = ""
        self.t_url = 0.0
        got = threading.Event()

        def read() -> None:   # the whole standard error, so the pipe never fills
            for line in self.proc.stderr:
                self.lines.append(line)
                m = URL.search(line)
                if m and not self.url:
                    self.url, self.t_url = m.group(1), time.monotonic()
                    got.set()
            got.set()

        self.reader = threading.Thread(target=read, daemon=True)
        self.reader.start()
        got.wait(90)
        if not self.url:
            self.stop()
            raise AssertionError("no 'monitor: URL' line:\n" + "".join(self.lines))

    @property
    def base(self) -> str:
        return self.url.split("/?", 1)[0]

    def wait(self, timeout: float = 60.0) -> int:
        rc = self.proc.wait(timeout)
        self.reader.join(5)
        return rc

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()


@pytest.fixture(scope="module")
def chromium():
    path = _need_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def screenshots(tmp_path_factory) -> Path:
    folder = os.environ.get("FLOWEARS_SCREENSHOTS")
    path = Path(folder) if folder else tmp_path_factory.mktemp("screenshots")
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="module")
def live_run(chromium, tmp_path_factory):
    """The standard graph at real-time pace on the demo played twice (20 s: time for every test of the
    page while it runs, on a slow machine too), with the monitor on a free port."""
    import numpy as np
    import soundfile as sf

    from flowears.sim import demo_input

    folder = tmp_path_factory.mktemp("live")
    x, rate = sf.read(demo_input(), dtype="float32")
    sf.write(folder / "demo_twice.wav", np.concatenate([x, x]), rate, subtype="FLOAT")
    out = folder / "run"
    served = Served(["run", "graphs/manyears.yaml", "-a", f"input={folder / 'demo_twice.wav'}", "-o", str(out),
                     "--monitor", "0", "--pace", "-q"], ROOT)
    served.out = out
    yield served
    served.stop()
