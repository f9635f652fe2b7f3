"""Bad audio inputs: NaN and inf samples, truncated and unfinished WAV headers, folders and non-audio files.

Each case runs the real command line in this process (``flowears.cli.main``) on a small FileSource -> WavSink
graph, and asserts the exact message, the exit code and what the run wrote.
"""

from __future__ import annotations

import ctypes.util
import importlib.util
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from flowears import api
from flowears.block import StreamMeta
from flowears.blocks.io import AudioInput, FileSource
from flowears.cli import main
from flowears.testing import run_block

ROOT = Path(__file__).resolve().parents[2]
RATE = 16000
FIX = "the input is damaged (a broken driver, or a tool that wrote NaN). Repair or re-export it, or set " \
      "nonfinite: zero (--set src.nonfinite=zero) to replace such samples with 0 and count them"


@pytest.fixture
def here(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


def noise(seconds: float, channels: int = 4, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((int(seconds * RATE), channels)) * 0.1).astype(np.float32)


def passthrough(folder: Path, source: str = "io.FileSource", key: str = "path", name: str = "in.wav") -> Path:
    path = folder / "g.yaml"
    path.write_text(f"flowears: 1\nblocks:\n  src: {{type: {source}, {key}: {name}, hop: 128}}\n"
                    f"  out: {{type: io.WavSink, path: out.wav, subtype: FLOAT}}\nconnect:\n  - src -> out\n")
    return path


def run(capsys, *argv: str) -> tuple[int, str]:
    code = main(["run", *argv])
    return code, capsys.readouterr().err


# ----------------------------------------------------------------------------------------- NaN and inf
BAD = [  # channel, sample, value, how the message names it
    (3, 20000, np.nan, "channel 3 (counting from 0) is NaN at 1.250 s (sample 20000)"),
    (0, 0, np.inf, "channel 0 (counting from 0) is +inf at 0.000 s (sample 0)"),
    (1, 8191, -np.inf, "channel 1 (counting from 0) is -inf at 0.512 s (sample 8191)"),
    (2, 20799, np.nan, "channel 2 (counting from 0) is NaN at 1.300 s (sample 20799)"),  # the last sample
]


@pytest.mark.parametrize("channel,sample,value,said", BAD, ids=["nan", "inf-first", "neg-inf", "nan-last"])
@pytest.mark.parametrize("source,key", [("io.FileSource", "path"), ("io.AudioInput", "input")])
def test_a_non_finite_sample_stops_the_run_naming_file_channel_and_time(here, capsys, channel, sample, value, said,
                                                                        source, key):
    x = noise(1.3)
    x[sample, channel] = value
    sf.write(here / "in.wav", x, RATE, subtype="FLOAT")
    code, err = run(capsys, str(passthrough(here, source, key)), "-o", "o")
    kind = source.split(".")[1]
    assert code == 1
    assert f"flowears: error: source 'src' (io.{kind}) failed: in.wav: {said}; {FIX}" in err
    assert "internal error" not in err and "Traceback" not in err
    # Nothing read before the bad batch is lost: the output holds the input up to it, exactly.
    y, _ = sf.read(here / "o" / "out.wav", dtype="float32")
    batch = 64 * 128
    assert len(y) == sample // batch * batch
    np.testing.assert_array_equal(y, x[:len(y)])


def test_the_message_counts_the_non_finite_samples_of_the_batch(here, capsys):
    x = noise(0.3)
    x[1000:1010, 2] = np.nan
    sf.write(here / "in.wav", x, RATE, subtype="DOUBLE")
    code, err = run(capsys, str(passthrough(here)), "-o", "o")
    assert code == 1
    assert ("in.wav: channel 2 (counting from 0) is NaN at 0.062 s (sample 1000, the first of 10 non-finite "
            "samples in 0.000-0.300 s); ") in err


def test_the_manyears_graph_names_the_bad_sample_instead_of_an_internal_error(here, capsys):
    x = noise(0.3, channels=8)
    x[3000, 5] = np.nan
    sf.write(here / "rec.wav", x, RATE, subtype="FLOAT")
    code, err = run(capsys, str(ROOT / "graphs" / "manyears.yaml"), "-a", "input=rec.wav", "-a", "array=cube8",
                    "-o", "o")
    assert code == 1
    assert (f"flowears: error: source 'src' (io.AudioInput) failed: rec.wav: channel 5 (counting from 0) is NaN "
            f"at 0.188 s (sample 3000); {FIX}") in err
    assert "internal error" not in err


def test_nonfinite_zero_replaces_and_counts_them(here, capsys):
    x = noise(0.5)
    x[100, 1] = np.nan
    x[5000:5003, 3] = np.inf
    sf.write(here / "in.wav", x, RATE, subtype="FLOAT")
    code, err = run(capsys, str(passthrough(here)), "-o", "o", "--set", "src.nonfinite=zero")
    assert code == 0
    assert ("flowears: in.wav: replaced 4 non-finite samples with 0 (nonfinite: zero); the first in channel 1 "
            "(counting from 0) at 0.006 s (sample 100)") in err
    y, _ = sf.read(here / "o" / "out.wav", dtype="float32")
    np.testing.assert_array_equal(y[:len(x)], np.nan_to_num(x, nan=0.0, posinf=0.0))
    assert json.loads((here / "o" / "run.json").read_text())["repaired_samples"] == {"src": 4}


@pytest.mark.parametrize("cls,key", [(FileSource, "path"), (AudioInput, "input")])
def test_repaired_samples_property_counts_over_batches(tmp_path, cls, key):
    x = noise(0.4, channels=2)
    x[::1000, 0] = np.nan  # one every 1000 samples, in every batch
    sf.write(tmp_path / "in.wav", x, RATE, subtype="FLOAT")
    src = cls(**{key: str(tmp_path / "in.wav")}, hop=64, nonfinite="zero")
    out = run_block(src, meta=src.derive(StreamMeta()), batch=5)["samples"]
    assert src.repaired_samples == len(x[::1000]) and np.isfinite(out).all()
    assert cls(**{key: str(tmp_path / "in.wav")}).repaired_samples == 0


def test_nonfinite_accepts_only_its_choices(here):
    sf.write(here / "in.wav", noise(0.1), RATE, subtype="FLOAT")
    g = passthrough(here)
    (d,) = api.check(g, sets={"src.nonfinite": "drop"})
    assert d.message == "block 'src' (io.FileSource): parameter 'nonfinite' must be one of 'error', 'zero'; got 'drop'"


def test_integer_files_are_not_affected(here, capsys):
    x = noise(0.2)
    sf.write(here / "in.wav", x, RATE, subtype="PCM_16")
    assert run(capsys, str(passthrough(here)), "-o", "o")[0] == 0


def _live_missing() -> list[str]:
    missing = [] if ctypes.util.find_library("portaudio") else ["libportaudio2"]
    if importlib.util.find_spec("sounddevice") is None:
        missing.append("sounddevice")
    if not Path("/usr/share/alsa/alsa.conf").is_file():
        missing.append("alsa-lib")
    return missing


@pytest.mark.skipif(bool(_live_missing()), reason=f"live-audio packages missing: {_live_missing()}")
@pytest.mark.parametrize("mode", ["error", "zero"])
def test_a_float_device_delivering_nan_is_named_and_recorded(tmp_path, mode):
    """The real capture path: PortAudio reads an ALSA file PCM that plays float32 samples with a NaN."""
    x = (np.random.default_rng(1).standard_normal((9600, 8)) * 0.1).astype("<f4")
    x[4800, 6] = np.nan
    x.tofile(tmp_path / "nan.raw")
    (tmp_path / "asoundrc").write_text(f'pcm.flowears_file8 {{\n type file\n slave.pcm "null"\n file "/dev/null"\n'
                                       f' infile "{tmp_path / "nan.raw"}"\n format "raw"\n}}\n')
    (tmp_path / "g.yaml").write_text(
        "flowears: 1\nblocks:\n  src: {type: io.DeviceSource, device: 'alsa:flowears_file8', profile: none, "
        f"format: float32, channels: 8, duration: 0.2, record: rec.wav, nonfinite: {mode}}}\n"
        "  out: {type: io.WavSink, path: out.wav}\nconnect:\n  - src -> out\n")
    env = dict(os.environ, ALSA_CONFIG_PATH=f"/usr/share/alsa/alsa.conf:{tmp_path / 'asoundrc'}",
               JACK_DEFAULT_SERVER="flowears-no-server", JACK_NO_START_SERVER="1")
    proc = subprocess.run([sys.executable, "-m", "flowears.cli", "run", "g.yaml", "-o", "o"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=60)
    rec, _ = sf.read(tmp_path / "o" / "rec.wav", dtype="float32")
    if mode == "error":
        assert proc.returncode == 1, proc.stderr
        assert ("flowears: error: source 'src' (io.DeviceSource) failed: device [0] 'flowears_file8' (ALSA): "
                "channel 6 (counting from 0) is NaN at 0.100 s (sample 4800); the driver or sound server delivered "
                "broken samples (format: int16 cannot carry NaN), or set nonfinite: zero (--set src.nonfinite=zero) "
                "to replace such samples with 0 and count them") in proc.stderr
        assert np.isnan(rec[4800, 6])  # the recording keeps what the device delivered, bad block included
        np.testing.assert_array_equal(rec[:4800], x[:4800])
    else:
        assert proc.returncode == 0, proc.stderr
        assert json.loads((tmp_path / "o" / "run.json").read_text())["repaired_samples"] == {"src": 1}
        assert rec[4800, 6] == 0 and np.isfinite(rec).all()


# ------------------------------------------------------------------------------- WAV headers and chunks
def _cut(path: Path, keep: float) -> int:
    """Keep the first ``keep`` of the file's bytes (an interrupted recording); return the bytes kept."""
    data = path.read_bytes()
    n = int(len(data) * keep)
    path.write_bytes(data[:n])
    return n


@pytest.mark.parametrize("subtype,bytes_per_frame", [("FLOAT", 16), ("PCM_16", 8), ("PCM_24", 12), ("DOUBLE", 32)])
def test_a_truncated_data_chunk_is_read_to_its_end_with_one_warning(here, capsys, subtype, bytes_per_frame):
    x = noise(1.0)
    sf.write(here / "in.wav", x, RATE, subtype=subtype)
    header = (here / "in.wav").stat().st_size - len(x) * bytes_per_frame
    kept = _cut(here / "in.wav", 0.6)
    present = (kept - header) // bytes_per_frame
    code, err = run(capsys, str(passthrough(here)), "-o", "o")
    assert code == 0
    warning = (f"flowears: warning: in.wav: the header says 1.00 s of audio but the file holds {present / RATE:.2f} s "
               f"(truncated, e.g. an interrupted recording); reading the {present / RATE:.2f} s present")
    assert err.count(warning) == 1, err
    y, _ = sf.read(here / "o" / "out.wav", dtype="float32")
    np.testing.assert_allclose(y[:present], x[:present], atol=1 / 2 ** 15)
    src = FileSource(path="in.wav", hop=128)
    assert src.derive(StreamMeta()).total_frames == -(-present // 128)
    run_block(src, meta=src.derive(StreamMeta()), batch=7)
    assert src.samples_read == present
    assert src.input_warnings == [warning.removeprefix("flowears: warning: ")]


def test_check_warns_once_about_a_truncated_file(here, capsys):
    sf.write(here / "in.wav", noise(0.5), RATE, subtype="PCM_16")
    _cut(here / "in.wav", 0.5)
    assert main(["check", str(passthrough(here))]) == 0
    err = capsys.readouterr().err
    assert err.count("flowears: warning: in.wav: the header says 0.50 s of audio but the file holds 0.25 s") == 1


def test_an_rf64_file_cut_short_is_read_to_its_end_with_a_warning(here, capsys):
    x = noise(0.5)
    sf.write(here / "in.wav", x, RATE, subtype="FLOAT", format="RF64")
    _cut(here / "in.wav", 0.5)
    present = sf.info(str(here / "in.wav")).frames
    code, err = run(capsys, str(passthrough(here)), "-o", "o")
    assert code == 0
    assert (f"in.wav: the header says 0.50 s of audio but the file holds {present / RATE:.2f} s (truncated") in err
    np.testing.assert_array_equal(sf.read(here / "o" / "out.wav", dtype="float32")[0][:present], x[:present])


def _data_size_offset(path: Path) -> int:
    return path.read_bytes().index(b"data") + 4


def test_an_unfinished_header_is_read_whole_with_a_warning(here, capsys):
    """A recording killed before its header was written: libsndfile alone reads 0 frames."""
    x = noise(0.5)
    sf.write(here / "in.wav", x, RATE, subtype="PCM_16")
    data = bytearray((here / "in.wav").read_bytes())
    at = _data_size_offset(here / "in.wav")
    data[at:at + 4] = struct.pack("<I", 0)
    (here / "in.wav").write_bytes(bytes(data))
    assert sf.info(str(here / "in.wav")).frames == 0
    code, err = run(capsys, str(passthrough(here)), "-o", "o")
    assert code == 0
    assert ("flowears: warning: in.wav: the header says 0 s of audio but 0.50 s follow it (a header never finished: "
            "the recording was killed or cut off); reading the 0.50 s present") in err
    y, _ = sf.read(here / "o" / "out.wav", dtype="float32")
    np.testing.assert_allclose(y[:len(x)], x, atol=1 / 2 ** 15)
    src = FileSource(path="in.wav", hop=100)
    run_block(src, meta=src.derive(StreamMeta()), batch=3)
    assert src.samples_read == len(x)


def test_an_empty_data_chunk_followed_by_another_chunk_is_an_empty_file(here):
    sf.write(here / "in.wav", noise(0.0), RATE, subtype="PCM_16")
    data = (here / "in.wav").read_bytes() + b"LIST" + struct.pack("<I", 4) + b"INFO"
    (here / "in.wav").write_bytes(data)
    src = FileSource(path="in.wav", hop=128)
    assert src.derive(StreamMeta()).total_frames == 0 and src.input_warnings == []


def test_a_streaming_size_is_read_to_the_end_without_a_warning(here, capsys):
    x = noise(0.2)
    sf.write(here / "in.wav", x, RATE, subtype="PCM_16")
    data = bytearray((here / "in.wav").read_bytes())
    at = _data_size_offset(here / "in.wav")
    data[at:at + 4] = struct.pack("<I", 0xFFFFFFFF)
    (here / "in.wav").write_bytes(bytes(data))
    code, err = run(capsys, str(passthrough(here)), "-o", "o")
    assert code == 0 and "warning" not in err
    src = FileSource(path="in.wav", hop=100)
    run_block(src, meta=src.derive(StreamMeta()), batch=3)
    assert src.samples_read == len(x) and src.input_warnings == []


@pytest.mark.parametrize("content,said", [
    (b"not audio at all", "in.wav: cannot read as audio (Format not recognised)"),
    (b"RIFF\x24\x00\x00\x00WAVEfmt ", "in.wav: cannot read as audio (Error in WAV file. No 'data' chunk marker)"),
    (b"", "in.wav: cannot read as audio (the file is empty)"),
], ids=["text", "header-only", "empty"])
def test_a_file_that_is_not_audio(here, capsys, content, said):
    (here / "in.wav").write_bytes(content)
    code, err = run(capsys, str(passthrough(here)), "-o", "o")
    assert code == 2
    assert f"g.yaml:3:3: error: block 'src' (io.FileSource): {said}" in err
    assert "; for ManyEars .raw files set format: raw, channels and sample_rate" in err


# ---------------------------------------------------------------------------------------- folders as input
def test_a_scene_folder_suggests_its_recording(here, capsys):
    (here / "scene" / "sources").mkdir(parents=True)
    sf.write(here / "scene" / "mixture.wav", noise(0.1), RATE)
    (here / "scene" / "truth.json").write_text("{}")
    code, err = run(capsys, str(passthrough(here, name="scene")), "-o", "o")
    assert code == 2
    assert ("g.yaml:3:3: error: block 'src' (io.FileSource): input 'scene' is a folder, not an audio file; it holds "
            "a scene (truth.json): give its recording, e.g. -a input=scene/mixture.wav") in err


def test_a_folder_of_recordings_names_them(here, capsys):
    (here / "recs").mkdir()
    for name in ("a.wav", "b.flac", "c.wav", "d.wav", "notes.txt"):
        (here / "recs" / name).write_bytes(b"")
    code, err = run(capsys, str(passthrough(here, "io.AudioInput", "input", "recs")), "-o", "o")
    assert code == 2
    assert ("error: block 'src' (io.AudioInput): input 'recs' is a folder, not an audio file; it holds a.wav, b.flac, "
            "c.wav (and 1 more): give one of them, e.g. -a input=recs/a.wav") in err


def test_an_empty_folder(here, capsys):
    (here / "empty").mkdir()
    code, err = run(capsys, str(passthrough(here, name="empty")), "-o", "o")
    assert code == 2
    assert ("input 'empty' is a folder, not an audio file; it holds no audio file (.wav, .flac, .ogg, .raw); give an "
            "audio file, e.g. -a input=PATH") in err
