"""Live-audio scenarios, each run in its own Python process by tests/live (never collected by pytest).

PortAudio reads the ALSA configuration and looks for a JACK server once, when it
initialises (at ``import sounddevice``), so every scenario runs in a fresh process
whose environment (``ALSA_CONFIG_PATH``, ``JACK_DEFAULT_SERVER``) the test set up.

Usage: ``python scenarios.py NAME ARGS_JSON``.  Each scenario saves arrays to
``ARGS["out"]/NAME.npz`` and prints one JSON line (the last line of stdout) for the
test to check.  Nothing here asserts: the tests do.
"""

from __future__ import annotations

import io
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _plain(value):
    """JSON-safe copy of a report (events are dicts with a text form)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _frames(samples: np.ndarray) -> np.ndarray:
    """(T, M, H) hops -> (T*H, M) frames."""
    t, m, h = samples.shape
    return samples.transpose(0, 2, 1).reshape(t * h, m)


# ------------------------------------------------------------------ JACK clients
class Player:
    """A JACK client that loops ``x`` (n, C) float32 on its outputs and wires them to new input ports."""

    def __init__(self, x: np.ndarray, name: str = "flowears_player") -> None:
        import jack

        self.x = np.ascontiguousarray(x, np.float32)
        self.client = jack.Client(name, no_start_server=True)
        self.outs = [self.client.outports.register(f"out_{i}") for i in range(x.shape[1])]
        self.pos = 0
        self.xruns = 0  # the server notifies every client of every xrun
        self.client.set_process_callback(self._process)
        self.client.set_xrun_callback(self._xrun)
        self.client.activate()
        self._stop = threading.Event()
        self.connected: list[str] = []
        threading.Thread(target=self._connect, daemon=True).start()

    def _xrun(self, delay: float) -> None:
        self.xruns += 1

    def _process(self, frames: int) -> None:
        idx = np.arange(self.pos, self.pos + frames) % len(self.x)
        for i, port in enumerate(self.outs):
            port.get_array()[:] = self.x[idx, i]
        self.pos += frames

    def _connect(self) -> None:
        # PortAudio registers its ports when the stream opens (in_0, in_1, ...): wire out_k -> in_k.
        while not self._stop.is_set() and len(self.connected) < len(self.outs):
            ports = [p for p in self.client.get_ports(is_input=True, is_audio=True)
                     if not p.name.startswith(("system:", self.client.name + ":"))]
            for p in sorted(ports, key=lambda p: int(p.name.rsplit("_", 1)[-1])):
                k = int(p.name.rsplit("_", 1)[-1])
                if p.name not in self.connected and k < len(self.outs):
                    self.client.connect(self.outs[k], p)
                    self.connected.append(p.name)
            time.sleep(0.005)

    def close(self) -> None:
        self._stop.set()
        self.client.deactivate()
        self.client.close()


class Recorder:
    """A JACK client that records whatever output ports (other than system's) appear."""

    def __init__(self, channels: int, name: str = "flowears_recorder") -> None:
        import jack

        self.client = jack.Client(name, no_start_server=True)
        self.ins = [self.client.inports.register(f"in_{i}") for i in range(channels)]
        self.blocks: list[np.ndarray] = []
        self.xruns = 0
        self.client.set_process_callback(self._process)
        self.client.set_xrun_callback(self._xrun)
        self.client.activate()
        self._stop = threading.Event()
        self.connected: list[str] = []
        threading.Thread(target=self._connect, daemon=True).start()

    def _xrun(self, delay: float) -> None:
        self.xruns += 1

    def _process(self, frames: int) -> None:
        self.blocks.append(np.stack([p.get_array().copy() for p in self.ins], axis=1))

    def _connect(self) -> None:
        while not self._stop.is_set() and len(self.connected) < len(self.ins):
            ports = [p for p in self.client.get_ports(is_output=True, is_audio=True)
                     if not p.name.startswith(("system:", self.client.name + ":"))]
            for p in ports:
                k = int(p.name.rsplit("_", 1)[-1])
                if p.name not in self.connected and k < len(self.ins):
                    self.client.connect(p, self.ins[k])
                    self.connected.append(p.name)
            time.sleep(0.005)

    def close(self) -> np.ndarray:
        self._stop.set()
        self.client.deactivate()
        self.client.close()
        return np.concatenate(self.blocks) if self.blocks else np.zeros((0, len(self.ins)), np.float32)


# -------------------------------------------------------------------- scenarios
def alsa_capture(a: dict) -> dict:
    """Record the ALSA file PCM through io.DeviceSource (with --record) and keep every hop."""
    from flowears.blocks.io.device import DeviceSource
    from flowears.testing import run_block

    src = DeviceSource(device=a["device"], duration=a["duration"], buffer=a["duration"] + 1.0,
                       record=a.get("record"), **a.get("params", {}))
    t0 = time.perf_counter()
    out = run_block(src, batch=a.get("batch", 1), output_dir=a["out"])
    wall = time.perf_counter() - t0
    np.savez(Path(a["out"]) / "alsa_capture.npz", samples=out["samples"])
    return {"wall": wall, "samples_read": src.samples_read, "status": _plain(src.status())}


def _kill_when_recorded(pid: int, seconds: float, rec: Path, sig: str = "SIGTERM") -> None:
    import os
    import signal

    want = 80 + seconds * 48000 * 8 * 4  # WAV header + float32 frames of the 8-channel recording
    while not rec.exists() or rec.stat().st_size < want:
        time.sleep(0.01)
    os.kill(pid, getattr(signal, sig))


def graph_run(a: dict) -> dict:
    """Run a graph file (live or not) and return its live report; taps go to the npz."""
    import flowears

    stream = io.StringIO()
    if a.get("kill"):  # end the device's server once audio flows: [pid, seconds of audio recorded first]
        threading.Thread(target=_kill_when_recorded, args=(*a["kill"], Path(a["out"]) / "rec.wav"),
                         daemon=True).start()
    if a.get("interrupt"):  # Ctrl-C (or a.signal) to this process after this many seconds of audio
        import os

        threading.Thread(target=_kill_when_recorded, args=(os.getpid(), a["interrupt"],
                         Path(a["out"]) / "rec.wav", a.get("signal", "SIGINT")), daemon=True).start()
    t0 = time.perf_counter()
    player = Player(np.load(a["play"])["x"]) if a.get("play") else None
    try:
        result = flowears.run(a["graph"], args=a.get("args"), taps=a.get("taps", []), output_dir=a["out"],
                              stream=stream, processes=a.get("processes"))
    finally:
        if player is not None:
            player.close()
    wall = time.perf_counter() - t0
    np.savez(Path(a["out"]) / "graph_run.npz", **{k.replace(".", "__"): v for k, v in result.taps.items()})
    return {"wall": wall, "wall_seconds": result.wall_seconds, "audio_seconds": result.audio_seconds,
            "interrupted": result.interrupted,
            "live": _plain(result.live), "report": stream.getvalue(), "stages": result.stages,
            "connected": player.connected if player else [], "xruns": player.xruns if player else None}


def check_error(a: dict) -> dict:
    """Load (check) a graph with each of ``cases`` (graph args); on JACK, watch for any audio port registered."""
    registered: list[str] = []
    watcher = None
    if a.get("watch_jack"):
        import jack

        watcher = jack.Client("flowears_watcher", no_start_server=True)

        @watcher.set_port_registration_callback
        def _port(port, register):  # PortAudio registers its ports only when it opens a stream
            if register:
                registered.append(port.name)

        watcher.activate()
    import flowears
    from flowears.diagnostics import GraphError

    results = []
    for args in a["cases"]:
        error = None
        try:
            flowears.api.load(a["graph"], args=args)
        except GraphError as exc:
            error = str(exc)
        results.append(error)
    time.sleep(0.1)
    before = list(registered)
    if a.get("control"):  # the watcher does see a stream that opens: a short valid capture
        from flowears.blocks.io.device import DeviceSource
        from flowears.testing import run_block

        run_block(DeviceSource(device=a["control"], duration=0.05), output_dir=a.get("out", "."))
        time.sleep(0.1)
    if watcher is not None:
        watcher.deactivate()
        watcher.close()
    return {"errors": results, "ports_registered": before, "control_ports": registered[len(before):]}


def play(a: dict) -> dict:
    """Play a file through io.DeviceSink on JACK while a JACK client records the sink's ports."""
    import flowears

    rec = Recorder(a["channels"])
    stream = io.StringIO()
    t0 = time.perf_counter()
    result = flowears.run(a["graph"], args=a.get("args"), output_dir=a["out"], stream=stream)
    wall = time.perf_counter() - t0
    time.sleep(0.05)
    y = rec.close()
    np.savez(Path(a["out"]) / "play.npz", recorded=y)
    sink = next(b for b in result.profile if b.startswith("spk"))
    return {"wall": wall, "connected": rec.connected, "profile_calls": result.profile[sink].calls, "xruns": rec.xruns,
            "report": stream.getvalue()}


def resolve(a: dict) -> dict:
    """Resolve device specs with flowears.devices.find_device; errors come back as text."""
    from flowears.devices import DeviceError, find_device

    out = {}
    for spec in a["specs"]:
        try:
            found = find_device(spec, a.get("kind", "input"))
            out[spec] = {"index": found.index, "name": found.name, "hostapi": found.hostapi,
                         "profile": found.profile.name if found.profile else None}
        except DeviceError as exc:
            out[spec] = {"error": str(exc)}
    return out


def devices_table(a: dict) -> dict:
    """What ``flowears devices --profiles`` prints."""
    from flowears.live_cli import describe_devices, format_devices, format_profiles

    return {"table": format_devices(describe_devices()) + "\n\n" + format_profiles()}


SCENARIOS = {f.__name__: f for f in (devices_table, resolve, alsa_capture, graph_run, check_error, play)}

if __name__ == "__main__":
    name, args = sys.argv[1], json.loads(sys.argv[2])
    print(json.dumps(_plain(SCENARIOS[name](args))), flush=True)
