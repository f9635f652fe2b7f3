"""io.DeviceSource through PortAudio and ALSA: an ALSA file PCM plays a known 8-channel recording."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf
from live_support import HERE, RATE, run_scenario

import flowears

FLOWEARS = [sys.executable, "-c", "import sys; from flowears.cli import main; sys.exit(main(sys.argv[1:]))"]


def _frames(samples: np.ndarray) -> np.ndarray:
    t, m, h = samples.shape
    return samples.transpose(0, 2, 1).reshape(t * h, m)


def test_records_8_channels_at_48k_bit_exact(alsa_pcm):
    n = alsa_pcm.frames
    got = run_scenario("alsa_capture", {"device": "profile:alsa_file8", "duration": n / RATE,
                                        "out": str(alsa_pcm.out), "record": "rec.wav"}, alsa_pcm.env)
    samples = np.load(alsa_pcm.out / "alsa_capture.npz")["samples"]
    assert samples.dtype == np.float32 and samples.shape == (-(-n // 512), 8, 512)
    y = _frames(samples)
    np.testing.assert_array_equal(y[:n] * 32768.0, alsa_pcm.x.astype(np.float32))
    assert not y[n:].any(), "the last partial hop is padded with zeros"
    st = got["status"]
    assert got["samples_read"] == n and st["frames_captured"] == n and st["frames_read"] == n
    assert st["end_reason"] == f"duration {n / RATE:g} s reached"
    assert st["overflows"] == 0 and st["underflows"] == 0 and st["dropped_frames"] == 0
    assert "flowears_file8" in st["device"] and "8 ch at 48000 Hz int16" in st["device"]
    # --record: the raw input, complete, in the device's format
    rec, rate = sf.read(alsa_pcm.out / "rec.wav", dtype="int16")
    assert rate == RATE and sf.info(alsa_pcm.out / "rec.wav").subtype == "PCM_16"
    np.testing.assert_array_equal(rec, alsa_pcm.x)


@pytest.mark.parametrize("channel_map", [[6, 0, 3], [0, 1, 2]])
def test_channel_map_picks_and_orders_device_channels(alsa_pcm, channel_map):
    n = alsa_pcm.frames
    mics = [[0.05 * i, 0.0, 0.0] for i in range(len(channel_map))]
    got = run_scenario("alsa_capture", {"device": "profile:alsa_file8", "duration": n / RATE, "out": str(alsa_pcm.out),
                                        "params": {"channel_map": channel_map, "array": mics}}, alsa_pcm.env)
    y = _frames(np.load(alsa_pcm.out / "alsa_capture.npz")["samples"])
    assert y.shape[1] == len(channel_map) and "channels " + str(channel_map) in got["status"]["device"]
    assert "8 ch at 48000 Hz" in got["status"]["device"]  # all 8 device channels open, 3 kept
    np.testing.assert_array_equal(y[:n] * 32768.0, alsa_pcm.x[:, channel_map].astype(np.float32))


@pytest.mark.parametrize("processes", [None, 2])
def test_device_source_and_file_source_give_identical_outputs(alsa_pcm, tmp_path, processes):
    # live runs stay in one process by default; --processes 2 pipelines them, with the same bits
    n = alsa_pcm.frames
    taps = ["src.samples", "stft.spectra", "istft.samples"]
    live = run_scenario("graph_run", {"graph": str(HERE / "from_device.yaml"), "args": {"duration": n / RATE},
                                      "taps": taps, "out": str(alsa_pcm.out), "processes": processes}, alsa_pcm.env)
    assert live["live"] is not None, "a device source runs live"
    assert len(live["stages"]) == (processes or 1), live["stages"]
    if processes:
        assert len(live["live"]["stages_processing_ms_median"]) == processes
        assert "stages" in live["report"]
    dev = np.load(alsa_pcm.out / "graph_run.npz")
    file_out = tmp_path / "file_run"
    ref = flowears.run(HERE / "from_file.yaml", args={"path": str(alsa_pcm.raw)}, taps=taps, output_dir=file_out)
    assert ref.live is None
    for tap in taps:
        want, got = ref.taps[tap], dev[tap.replace(".", "__")]
        assert got.shape == want.shape, tap
        np.testing.assert_array_equal(got, want, err_msg=tap)
    a, _ = sf.read(alsa_pcm.out / "out.wav", dtype="float32")
    b, _ = sf.read(file_out / "out.wav", dtype="float32")
    assert a.shape == b.shape == (n, 8)
    np.testing.assert_array_equal(a, b)


def test_mismatches_fail_before_any_audio_with_what_the_device_offers(alsa_pcm):
    graph = str(HERE / "mismatch.yaml")
    cases = [
        ({"array": "uma16"}, ["array 'uma16' has 16 microphones", "delivers 8 channels",
                              "profile 'alsa_file8'"]),
        ({"sample_rate": 44100}, ["profile 'alsa_file8' lists rates 48000 Hz, not 44100 Hz"]),
        ({"channel_map": [0, 1, 2, 3]}, ["array 'cube8' has 8 microphones", "delivers 4 channels",
                                          "channel_map [0, 1, 2, 3]", "up to 128 input channels"]),
        ({"channel_map": [0, 1, 2, 3, 4, 5, 6, 9]}, ["channel_map [0, 1, 2, 3, 4, 5, 6, 9] uses device channel 9",
                                                    "the card's profile 'alsa_file8' opens 8 channels (0..7)"]),
        ({"device": "device:no-such-card"}, ["no input device matches name containing 'no-such-card'",
                                             "[0] 'flowears_file8' (ALSA): 128 in"]),
    ]
    got = run_scenario("check_error", {"graph": graph, "cases": [c for c, _ in cases]}, alsa_pcm.env)
    for (args, needles), error in zip(cases, got["errors"]):
        assert error is not None, args
        for needle in needles:
            assert needle in error, (args, needle, error)
        assert "mismatch.yaml:" in error and "block 'mic' (io.DeviceSource)" in error


def test_device_specs_resolve_through_portaudio(alsa_pcm):
    ok = ["device:flowears_file8", "alsa:flowears_file8", "flowears_file8", "device:FILE8", "0", "device:0",
          "profile:alsa_file8", "alsa_file8", "device:flowears@alsa", "device:default"]
    bad = {"device:flowears@jack": "in host API 'jack'", "jack:": "no JACK host API",
           "alsa:hw:7,0": "no input device matches ALSA device 'hw:7,0'", "device:9": "matches index 9",
           "profile:uma8": "profile 'uma8'"}
    got = run_scenario("resolve", {"specs": ok + list(bad)}, alsa_pcm.env)
    for spec in ok:
        assert got[spec] == {"index": 0, "name": "flowears_file8", "hostapi": "ALSA", "profile": "alsa_file8"}, spec
    for spec, needle in bad.items():
        assert needle in got[spec].get("error", ""), (spec, got[spec])
        if spec != "jack:":  # every other error lists the input devices there are
            assert "[0] 'flowears_file8' (ALSA): 128 in" in got[spec]["error"], (spec, got[spec])


def test_flowears_devices_lists_the_pcm_with_its_rates_and_profile(alsa_pcm):
    proc = subprocess.run([*FLOWEARS, "devices", "--json"], env=alsa_pcm.env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    devices = json.loads(proc.stdout)["devices"]
    pcm = next(d for d in devices if d["name"] == "flowears_file8")
    assert pcm["profile"] == "alsa_file8" and pcm["input_channels"] == 128 and pcm["input_rates_channels"] == 8
    assert 48000.0 in pcm["input_rates"] and 16000.0 in pcm["input_rates"]
    table = run_scenario("devices_table", {}, alsa_pcm.env)["table"]
    assert "[0] flowears_file8  -- ALSA" in table and "profile: alsa_file8" in table
    assert "8soundsusb" in table and "respeaker_usb4" in table
