"""Real-time runs against a JACK server on the dummy driver: pacing, the live report, overflows, playback,
mismatches and a server that dies mid-run."""

from __future__ import annotations

import os

import numpy as np
import pytest
import soundfile as sf
from live_support import HERE, RATE, _require, jack_env, run_scenario, start_jackd, stop_jackd

HOP_MS = 512 / RATE * 1e3


def _signal(seconds: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((int(seconds * RATE), 8)) * 0.1).astype(np.float32)


def _assert_arrives_exactly(played: np.ndarray, got: np.ndarray, looped: bool, max_wait: float | None = None,
                            gaps_allowed: int = 0) -> int:
    """Each channel of ``got`` is zero until its JACK port got connected, then exactly ``played``.

    The test's JACK client wires its ports one by one as PortAudio registers them, so each channel
    starts on its own; from then on every sample must be the next one of ``played`` (which repeats
    when ``looped``), except at most ``gaps_allowed`` jumps (samples lost at reported overflows: a
    missed JACK cycle skips samples, it never alters them).  Returns the largest number of jumps.
    """
    most = 0
    for ch in range(played.shape[1]):
        col, ref = got[:, ch], played[:, ch]
        where = {v: i for i, v in enumerate(ref)}  # random float32: every value is unique
        i = int(np.argmax(col != 0))
        assert col[i] != 0, f"channel {ch}: nothing arrived"
        if max_wait is not None:
            assert i < max_wait * RATE, f"channel {ch}: first sample after {i / RATE:.3f} s"
        jumps = -1
        while i < len(col):
            if col[i] == 0 and not looped:
                assert not col[i:].any(), f"channel {ch}: samples after the end of the file"
                break
            if col[i] == 0:  # a cycle the playing client missed (an xrun): skip it, count it
                i += int(np.argmax(col[i:] != 0)) if col[i:].any() else len(col) - i
                continue  # the jump is counted where the samples resume
            assert col[i] in where, f"channel {ch}: sample {i} ({col[i]!r}) was never played"
            start, jumps = where[col[i]], jumps + 1
            n = len(col) - i if looped else min(len(col) - i, len(ref) - start)
            want = ref[np.arange(start, start + n) % len(ref)]
            bad = np.nonzero(col[i:i + n] != want)[0]
            i += int(bad[0]) if len(bad) else n
        assert jumps <= gaps_allowed, f"channel {ch}: {jumps} discontinuities, {gaps_allowed} xruns reported"
        most = max(most, jumps)
    return most


def test_live_run_reports_real_time_figures_and_captures_exactly(jack_server, tmp_path):
    x = _signal(2.0, seed=11)
    np.savez(tmp_path / "play.npz", x=x)
    got = run_scenario("graph_run", {"graph": str(HERE / "live_capture.yaml"), "play": str(tmp_path / "play.npz"),
                                     "args": {"duration": 3.0}, "out": str(tmp_path)}, jack_server.env)
    live = got["live"]
    assert live is not None
    # real-time pace: the JACK clock delivers 3 s of audio in about 3 s (the ALSA file PCM takes ~0.02 s)
    assert 2.8 < got["wall_seconds"] < 6.0
    assert abs(live["audio_seconds"] - 3.0) < 0.02
    assert live["hop_ms"] == pytest.approx(HOP_MS)
    assert 0 < live["processing_ms_median"] <= live["processing_ms_p99"] < 5 * HOP_MS
    assert 0 < live["real_time_factor"] < 1
    mic = live["sources"]["mic"]
    assert mic["end_reason"] == "duration 3 s reached"
    assert mic["buffer_overruns"] == 0 and mic["dropped_frames"] == 0
    # PortAudio overflows (JACK xruns) happen only when the machine is overloaded; each one is listed
    assert mic["device_overflows"] == sum(e["count"] for e in mic["events"] if e["kind"] == "overflow")
    if mic["device_overflows"]:
        assert f"overflows {mic['overflows']}" in got["report"] and "input overflow reported" in got["report"]
    assert mic["latency"] >= 512 / RATE  # at least one JACK period
    assert live["latency_ms"] >= mic["latency"] * 1e3
    assert "live run ended:" in got["report"] and "p99" in got["report"] and "RTF" in got["report"]
    # the samples arrive bit-exact through PortAudio's JACK host API (float32 end to end)
    rec, rate = sf.read(tmp_path / "rec.wav", dtype="float32")
    assert rate == RATE and rec.shape == (3 * RATE, 8)
    _assert_arrives_exactly(x, rec, looped=True, max_wait=0.5, gaps_allowed=mic["device_overflows"] + got["xruns"])
    out, _ = sf.read(tmp_path / "out.wav", dtype="float32")
    assert out.shape == rec.shape and np.abs(out - rec).max() < 1e-5  # STFT -> ISTFT reconstructs


def test_live_run_in_two_pipeline_stages_reports_each_stage(jack_server, tmp_path):
    # (the bits of a staged live run against a file run: tests/live/test_live_alsa.py)
    got = run_scenario("graph_run", {"graph": str(HERE / "live_capture.yaml"), "args": {"duration": 2.0},
                                     "out": str(tmp_path), "processes": 2}, jack_server.env)
    live = got["live"]
    assert len(got["stages"]) == 2, got["stages"]
    assert abs(live["audio_seconds"] - 2.0) < 0.02 and 1.8 < got["wall_seconds"] < 5.0
    stages = live["stages_processing_ms_median"]
    assert len(stages) == 2 and all(0 < m < 5 * HOP_MS for m in stages)
    assert live["processing_ms_median"] == pytest.approx(max(stages), rel=0.5)
    assert live["latency_ms"] >= sum(stages)
    assert "(stages " in got["report"]
    mic = live["sources"]["mic"]
    assert mic["buffer_overruns"] == 0 and mic["dropped_frames"] == 0
    rec, _ = sf.read(tmp_path / "rec.wav", dtype="float32")
    out, _ = sf.read(tmp_path / "out.wav", dtype="float32")
    assert out.shape == rec.shape == (2 * RATE, 8) and np.abs(out - rec).max() < 1e-5


def test_processes_refused_by_a_program_with_threads_says_why(jack_server, tmp_path):
    # the test's JACK player runs threads in the process: forking is not safe, the run says so and goes on
    np.savez(tmp_path / "play.npz", x=_signal(1.0, seed=14))
    got = run_scenario("graph_run", {"graph": str(HERE / "live_capture.yaml"), "play": str(tmp_path / "play.npz"),
                                     "args": {"duration": 1.0}, "out": str(tmp_path), "processes": 2},
                       jack_server.env)
    assert len(got["stages"]) == 1
    assert "running in one process: the program runs other threads" in got["report"]
    assert abs(got["live"]["audio_seconds"] - 1.0) < 0.02


def test_a_slow_block_in_a_forked_stage_is_reported_as_falling_behind(jack_server, tmp_path):
    # the slow block runs in the second stage: its time is measured there and reaches the report
    got = run_scenario("graph_run", {"graph": str(HERE / "live_capture_late_slow.yaml"), "processes": 2,
                                     "args": {"duration": 1.5, "delay": 0.025, "buffer": 0.25},
                                     "out": str(tmp_path)}, jack_server.env)
    assert got["stages"][1][0] == "slow", got["stages"]
    live = got["live"]
    assert live["hops_over_budget"] > 0 and live["stages_processing_ms_median"][1] > HOP_MS
    assert live["processing_ms_median"] > HOP_MS
    assert any("falling behind in pipeline stage 2" in w for w in live["warnings"])
    mic = live["sources"]["mic"]
    assert mic["dropped_frames"] > 0 and mic["frames_read"] + mic["dropped_frames"] == mic["frames_captured"]
    assert sf.info(tmp_path / "out.wav").frames == mic["frames_read"]  # every hop read is in the output


def test_a_slow_block_overflows_and_the_loss_is_counted_and_reported(jack_server, tmp_path):
    got = run_scenario("graph_run", {"graph": str(HERE / "live_capture.yaml"),
                                     "args": {"duration": 1.5, "delay": 0.025, "buffer": 0.25},
                                     "out": str(tmp_path)}, jack_server.env)
    live = got["live"]
    mic = live["sources"]["mic"]
    assert mic["buffer_overruns"] > 0 and mic["overflows"] >= mic["buffer_overruns"]
    assert mic["dropped_frames"] > 0
    assert mic["frames_captured"] == 1.5 * RATE
    assert mic["frames_read"] + mic["dropped_frames"] == mic["frames_captured"]
    overruns = [e for e in mic["events"] if e["kind"] == "overrun"]
    assert overruns and sum(e["frames"] for e in overruns) == mic["dropped_frames"]
    assert all(e["t"] >= 0 and e["frame"] >= 0.25 * RATE for e in overruns)  # not before the buffer filled
    assert live["hops_over_budget"] > 0 and live["processing_ms_median"] > HOP_MS
    assert any("falling behind" in w for w in live["warnings"])
    # the way out, on a machine with a core to spare for the sound server
    cores = len(os.sched_getaffinity(0))
    assert any("--processes 2" in w for w in live["warnings"]) == (cores > 2)
    report = got["report"]
    assert "falling behind" in report and "input buffer full" in report and "frames lost" in report
    assert f"overflows {mic['overflows']}" in report
    rec = sf.info(tmp_path / "rec.wav")
    assert rec.frames == mic["frames_read"]  # the recording holds what the graph processed, complete


@pytest.mark.parametrize("channels", [8, 2])
def test_sink_plays_a_file_that_arrives_exactly(jack_server, tmp_path, channels):
    x = _signal(1.0, seed=12)[:, :channels]
    sf.write(tmp_path / "tone.wav", x, RATE, subtype="FLOAT")
    got = run_scenario("play", {"graph": str(HERE / "play.yaml"), "args": {"path": str(tmp_path / "tone.wav")},
                                "channels": 8, "out": str(tmp_path)}, jack_server.env)
    assert len(got["connected"]) == 8
    y = np.load(tmp_path / "play.npz")["recorded"]
    _assert_arrives_exactly(x, y[:, :channels], looped=False, gaps_allowed=got["xruns"])
    assert not y[:, channels:].any()  # a 2-channel input plays on the first 2 outputs, silence elsewhere
    assert "underflows" not in got["report"], got["report"]  # the sink reports underflows at the end
    assert got["wall"] >= 1.0  # paced by the device, not by the file


def test_jack_mismatches_fail_before_any_port_is_opened(jack_server):
    graph = str(HERE / "mismatch.yaml")
    cases = [
        ({"device": "jack:system", "profile": "none", "array": "uma16"},
         ["offers 8 input channels, but 16 are needed", "the array 'uma16' has 16 microphones"]),
        ({"device": "jack:system", "profile": "none", "array": "cube8", "sample_rate": 44100},
         ["refuses 8 channels at 44100 Hz", "rates (Hz, with 8 channels): 48000"]),
        ({"device": "jack:system", "profile": "none", "channel_map": [0, 1, 2, 9]},
         ["offers 8 input channels, but 10 are needed", "channel_map [0, 1, 2, 9]"]),
    ]
    got = run_scenario("check_error", {"graph": graph, "cases": [c for c, _ in cases], "watch_jack": True,
                                       "control": "profile:jack_dummy8"}, jack_server.env)
    for (args, needles), error in zip(cases, got["errors"]):
        assert error is not None, args
        for needle in needles:
            assert needle in error, (args, needle, error)
    assert got["ports_registered"] == [], "a stream was opened before the error"
    assert len(got["control_ports"]) == 8, "the watcher sees the 8 ports of a stream that does open"


def test_a_device_that_disappears_ends_the_run_cleanly(tmp_path):
    _require(jack=True)
    name = f"flowears-gone-{tmp_path.name}"[:60]
    proc = start_jackd(name)
    try:
        got = run_scenario("graph_run", {"graph": str(HERE / "live_capture.yaml"), "args": {"duration": 30.0},
                                         "kill": [proc.pid, 0.5], "out": str(tmp_path)}, jack_env(name),
                           timeout=40)
    finally:
        stop_jackd(proc)
    mic = got["live"]["sources"]["mic"]
    assert "stopped after" in mic["end_reason"] and "unplugged, or its sound server quit" in mic["end_reason"]
    assert got["wall"] < 12
    assert 0.5 <= got["audio_seconds"] < 3.0  # the server died after 0.5 s of audio
    rec, out = sf.info(tmp_path / "rec.wav"), sf.info(tmp_path / "out.wav")
    assert rec.frames == out.frames == mic["frames_read"]  # every output file complete
    assert f"mic: {mic['end_reason']}" in got["report"]


def test_ctrl_c_ends_a_live_run_with_every_file_complete(jack_server, tmp_path):
    got = run_scenario("graph_run", {"graph": str(HERE / "live_capture.yaml"), "args": {"duration": 30.0},
                                     "interrupt": 0.5, "out": str(tmp_path)}, jack_server.env)
    assert got["interrupted"] and got["wall"] < 10
    mic = got["live"]["sources"]["mic"]
    assert mic["end_reason"] == "the run stopped"
    rec, out = sf.read(tmp_path / "rec.wav", dtype="float32")[0], sf.read(tmp_path / "out.wav", dtype="float32")[0]
    assert len(rec) == mic["frames_read"] >= 0.5 * RATE
    # The scheduler stops at once on Ctrl-C, without draining the STFT's one-hop delay.
    assert len(rec) - 512 <= len(out) <= len(rec)
    np.testing.assert_allclose(out, rec[:len(out)], atol=1e-5)


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_end_a_live_run_like_ctrl_c(jack_server, tmp_path, signal_name):
    got = run_scenario("graph_run", {"graph": str(HERE / "live_capture.yaml"), "args": {"duration": 30.0},
                                     "interrupt": 0.5, "signal": signal_name, "out": str(tmp_path)}, jack_server.env)
    assert got["interrupted"] and got["wall"] < 10
    assert f"interrupted ({signal_name}); finishing the current batch" in got["_stderr"]
    mic = got["live"]["sources"]["mic"]
    assert mic["end_reason"] == "the run stopped"
    rec, out = sf.info(tmp_path / "rec.wav"), sf.info(tmp_path / "out.wav")
    assert rec.frames == mic["frames_read"] >= 0.5 * RATE and rec.frames - 512 <= out.frames <= rec.frames


def test_a_killed_live_run_leaves_readable_recordings(jack_server, tmp_path):
    """SIGKILL (the OOM killer, a power cut): the recording and the output lose at most about a second."""
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-m", "flowears.cli", "run", str(HERE / "live_capture.yaml"),
                             "-a", "duration=30", "-o", str(tmp_path / "o"), "-q"], env=jack_server.env,
                            stderr=subprocess.PIPE, cwd=str(HERE))
    rec = tmp_path / "o" / "rec.wav"
    deadline = time.time() + 30
    while time.time() < deadline and (not rec.exists() or rec.stat().st_size < 80 + 3.0 * RATE * 8 * 4):
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.02)
    written = (rec.stat().st_size - 80) // (8 * 4)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    got = sf.info(str(rec))
    assert written - RATE <= got.frames and sf.read(rec)[0].shape == (got.frames, 8)
    out = sf.info(str(tmp_path / "o" / "out.wav"))
    assert written - 2 * RATE <= out.frames <= got.frames + 2 * RATE
