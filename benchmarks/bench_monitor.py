"""What the browser monitor costs the run: CPU seconds of the flowears process, side by side.

Each configuration runs the standard graph on the demo played three times (30 s) in one process (the
monitor's own mode), as a child process whose CPU time (user + system, from ``wait4``) is the run's,
server thread included; the browser's CPU is its own and not counted.  Two figures: the whole process
(imports, loading, the run), and the run itself, from the moment the run says it starts (after
loading, checking and, with ``--monitor``, the server's start and aiohttp's import) to the end.  The
differences are small next to what other work on the machine does to CPU times, so the monitor's own
CPU is also read from ``run.json`` (``monitor``: the server thread's CPU time and the run thread's
time in the hub), and its share of the run's CPU printed.

- paced (real time, as when someone watches): without the monitor; with ``--monitor`` and no page open;
  with a page open (10 updates a second); with a page open listening to a source;
- as fast as it goes: without the monitor; with ``--monitor`` and no page open.

    python benchmarks/bench_monitor.py [--repeat 3] [--times 3]

Prints a Markdown table (median of the repeats) for docs/monitor.md.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
URL = re.compile(r"monitor: (http://\S+)")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a running process so far (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def long_input(folder: Path, times: int) -> Path:
    """The demo's recording played ``times`` times in a row, as a WAV in ``folder`` (a longer watch)."""
    import soundfile as sf

    with tempfile.TemporaryDirectory() as out:
        subprocess.run([sys.executable, "-m", "flowears.cli", "run", "graphs/manyears.yaml", "-o", out, "-q",
                        "--seconds", "0.1"], cwd=ROOT, check=True)
        demo = json.loads((Path(out) / "run.json").read_text())["input"]
    x, rate = sf.read(demo, dtype="float32")
    path = folder / f"demo_x{times}.wav"
    sf.write(path, np.tile(x, (times, 1)), rate, subtype="FLOAT")
    return path


def run_once(extra: list[str], page: str | None, browser) -> tuple[float, float, float, float]:
    """Whole-process CPU, the run's CPU, wall seconds and the monitor's own CPU (run.json) of one run.

    ``page``: None, "watch" or "listen".
    """
    with tempfile.TemporaryDirectory() as out:
        argv = [sys.executable, "-m", "flowears.cli", "run", "graphs/manyears.yaml", "-o", out,
                "--processes", "1", *extra]
        if page is not None and "--monitor" not in extra:
            argv += ["--monitor", "0"]
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
        url = None
        at_start = None
        lines: list[str] = []

        def drain() -> None:
            nonlocal url, at_start
            for line in proc.stderr:
                if line.startswith("flowears: running "):   # said right before the run starts its blocks
                    at_start = cpu_seconds(proc.pid)
                lines.append(line)
                m = URL.search(line)
                if m:
                    url = m.group(1)

        reader = threading.Thread(target=drain, daemon=True)
        reader.start()
        tab = None
        if page is not None:
            while url is None and proc.poll() is None:
                time.sleep(0.01)
            tab = browser.new_page()
            tab.goto(url)
            if page == "listen":
                tab.wait_for_function("document.querySelectorAll('#sources tbody tr:not(.gone)').length > 0",
                                      timeout=10000)
                tab.locator("#sources tbody tr:not(.gone) button[data-stream='postfiltered']").first.click()
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        reader.join(5)
        if tab is not None:
            tab.close()
        if status != 0 or at_start is None:
            raise RuntimeError("run failed:\n" + "".join(lines))
        total = usage.ru_utime + usage.ru_stime
        cost = json.loads((Path(out) / "run.json").read_text()).get("monitor")
        own = cost["server_cpu_seconds"] + cost["hub_cpu_seconds"] if cost else 0.0
        return total, total - at_start, wall, own


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--times", type=int, default=3, help="how many times the demo plays in a row")
    ns = parser.parse_args()
    from playwright.sync_api import sync_playwright

    folder = Path(tempfile.mkdtemp())
    source = ["-a", f"input={long_input(folder, ns.times)}"]

    configs = [
        ("paced, no monitor", ["--pace"], None),
        ("paced, --monitor, no page", ["--pace", "--monitor", "0"], None),
        ("paced, --monitor, page open (10 updates/s)", ["--pace"], "watch"),
        ("paced, --monitor, page open, listening", ["--pace"], "listen"),
        ("full speed, no monitor", [], None),
        ("full speed, --monitor, no page", ["--monitor", "0"], None),
    ]
    results: dict[str, list[tuple[float, float, float, float]]] = {name: [] for name, _, _ in configs}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=[
            "--no-sandbox", "--disable-gpu", "--no-first-run", "--autoplay-policy=no-user-gesture-required"])
        run_once(["--seconds", "1"], None, browser)   # the demo's cache and the imports warm
        for _ in range(ns.repeat):                    # interleaved: a slow spell of the machine hits them all
            for name, extra, page in configs:
                results[name].append(run_once(source + extra, page, browser))
        browser.close()
    shutil.rmtree(folder)
    print(f"| the demo {ns.times} times ({10 * ns.times} s), one process, median of {ns.repeat} | process CPU s "
          f"| run CPU s | run CPU vs no monitor "
          f"| monitor's own CPU s | its share of the run's CPU | wall s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    base: dict[str, float] = {}
    for name, _, _ in configs:
        total, run, wall, own = (statistics.median(r[i] for r in results[name]) for i in range(4))
        key = "paced" if name.startswith("paced") else "full"
        base.setdefault(key, run)
        share = statistics.median(r[3] / r[1] for r in results[name])
        print(f"| {name} | {total:.2f} | {run:.2f} | {100 * (run / base[key] - 1):+.1f} % | {own:.3f} | "
              f"{100 * share:.1f} % | {wall:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
