"""The io blocks on their own: raw ManyEars files, sinks aligned with the input, JSON lines."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import soundfile as sf

from flowears.block import Clock, RunContext, StreamMeta
from flowears.blocks.io import FileSource, JsonlSink, SourceWavs, WavSink
from flowears.testing import run_block


def test_raw_manyears_file_is_read_as_int16_interleaved(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.integers(-32768, 32767, size=(1000, 8), dtype=np.int16)
    x[0] = [-32768, 32767, 0, 1, -1, 2, -2, 3]
    (tmp_path / "rec.raw").write_bytes(x.astype("<i2").tobytes())
    src = FileSource(path=str(tmp_path / "rec.raw"), channels=8, sample_rate=48000, hop=128)
    meta = src.derive(StreamMeta())
    assert meta.sample_rate == 48000 and meta.total_frames == 8
    out = run_block(src, meta=meta, batch=3)["samples"]  # (T, M, H)
    got = out.transpose(0, 2, 1).reshape(-1, 8)
    np.testing.assert_array_equal(got[:1000], x.astype(np.float32) / 32768.0)
    assert not got[1000:].any() and got.shape[0] == 1024  # the last partial hop is zero-padded


def _ctx(block_id: str, meta: StreamMeta, sizes: dict, tmp_path: Path, clock: Clock, kinds=None) -> RunContext:
    return RunContext(block_id, {"samples": meta, "audio": meta, "tracks": meta, "data": meta}, {}, sizes, 0,
                      tmp_path, clock, input_kinds=kinds or {})


def test_wav_sink_drops_the_delay_and_stops_at_the_input_end(tmp_path):
    clock = Clock()
    meta = StreamMeta(sample_rate=16000.0, hop=4, delay=6)
    sink = WavSink(path="o.wav", subtype="PCM_16")
    sink.start(_ctx("out", meta, {"C": 1, "H": 4}, tmp_path, clock))
    stream = np.arange(-6, 14, dtype=np.float32) / 100  # stream sample i is input sample i - 6
    clock.input_samples = 10
    sink.process(samples=stream[:8].reshape(2, 1, 4))
    clock.finished_input = True
    sink.process(samples=stream[8:].reshape(3, 1, 4))
    sink.stop()
    y, _ = sf.read(tmp_path / "o.wav", dtype="float32")
    np.testing.assert_allclose(y, np.arange(10) / 100, atol=1 / 32768)


def test_wav_sink_clips_instead_of_wrapping(tmp_path):
    clock = Clock()
    sink = WavSink(path="loud.wav", subtype="PCM_16")
    sink.start(_ctx("out", StreamMeta(sample_rate=8000.0, hop=2), {"C": 1, "H": 2}, tmp_path, clock))
    sink.process(samples=np.array([[[1.5, -2.0]]], np.float32))
    sink.stop()
    y, _ = sf.read(tmp_path / "loud.wav", dtype="int16")
    assert list(y) == [32767, -32768]


def test_source_wavs_one_file_per_id_aligned_with_the_input(tmp_path):
    clock = Clock()
    meta = StreamMeta(sample_rate=8000.0, hop=2, delay=2)
    sink = SourceWavs(dir="sep")
    sink.start(_ctx("sep", meta, {"S": 2, "H": 2}, tmp_path, clock))
    tracks = np.full((4, 2, 5), -1.0)
    tracks[1:, 0, 0] = 7       # id 7 appears at frame 1 in slot 0
    tracks[3, 1, 0] = 9        # id 9 at frame 3 in slot 1
    audio = np.ones((4, 2, 2), np.float32)
    clock.input_samples = 8
    sink.process(audio=audio, tracks=tracks)
    clock.finished_input = True
    sink.process(audio=np.zeros((1, 2, 2), np.float32), tracks=tracks[3:])
    sink.stop()
    a, _ = sf.read(tmp_path / "sep" / "source_7.wav", dtype="float32")
    b, _ = sf.read(tmp_path / "sep" / "source_9.wav", dtype="float32")
    assert len(a) == len(b) == 8  # both as long as the input
    # frame l's hop holds input samples [2l - 2, 2l): frame 0 falls before the input, frame 1 is samples 0-1
    np.testing.assert_array_equal(a, [1, 1, 1, 1, 1, 1, 0, 0])
    np.testing.assert_array_equal(b, [0, 0, 0, 0, 1, 1, 0, 0])


def test_source_wavs_an_id_that_comes_back_in_another_slot_goes_on_in_its_file(tmp_path):
    # a revived track (its talker paused) keeps its id but may get another slot: its audio goes on in the
    # same file, zeros while it was away, and no second file appears
    clock = Clock()
    meta = StreamMeta(sample_rate=8000.0, hop=2, delay=0)
    sink = SourceWavs(dir="sep")
    sink.start(_ctx("sep", meta, {"S": 2, "H": 2}, tmp_path, clock))
    tracks = np.full((6, 2, 5), -1.0)
    tracks[0:2, 0, 0] = 3      # id 3 in slot 0, frames 0-1
    tracks[4:6, 1, 0] = 3      # away at frames 2-3, back at frames 4-5 in slot 1
    audio = np.arange(24, dtype=np.float32).reshape(6, 2, 2) + 1
    clock.input_samples = 12
    clock.finished_input = True
    sink.process(audio=audio, tracks=tracks)
    sink.stop()
    assert sorted(p.name for p in (tmp_path / "sep").iterdir()) == ["source_3.wav"]
    a, _ = sf.read(tmp_path / "sep" / "source_3.wav", dtype="float32")
    np.testing.assert_array_equal(a, [1, 2, 5, 6, 0, 0, 0, 0, 19, 20, 23, 24])


def test_jsonl_tracks_lines(tmp_path):
    clock = Clock()
    meta = StreamMeta(sample_rate=48000.0, hop=512, frame_length=1024)
    sink = JsonlSink(path="t.jsonl")
    sink.start(_ctx("log", meta, {}, tmp_path, clock, {"data": "tracks"}))
    tracks = np.full((2, 3, 5), -1.0)
    tracks[1, 2] = [4, 0.0, 1.0, 0.0, 0.75]
    sink.process(data=tracks)
    sink.stop()
    lines = [json.loads(line) for line in (tmp_path / "t.jsonl").read_text().splitlines()]
    assert lines[0] == {"frame": 0, "t": 0.0, "sources": []}
    src = lines[1]["sources"][0]
    assert lines[1]["t"] == round(512 / 48000, 6)
    assert src["id"] == 4 and src["azimuth"] == 90.0 and src["elevation"] == 0.0 and src["activity"] == 0.75


def _holes_supported(folder: Path) -> bool:
    probe = folder / "probe.bin"
    with probe.open("wb") as f:
        f.seek(1 << 22)
        f.write(b"\0")
    return probe.stat().st_blocks * 512 < 1 << 20


def test_source_wavs_a_long_absence_is_a_hole_in_the_file(tmp_path):
    # a live run of hours: an id heard at the start and again much later; the zeros between read back as
    # zeros, and (where the filesystem has holes) take no disk space
    clock = Clock()
    hop = 1024
    meta = StreamMeta(sample_rate=8000.0, hop=hop, delay=0)
    sink = SourceWavs(dir="sep")
    sink.start(_ctx("sep", meta, {"S": 1, "H": hop}, tmp_path, clock))
    frames = 300                                   # 307200 samples, more than 4 x SKIP_FRAMES
    tracks = np.full((frames, 1, 5), -1.0)
    tracks[:2, 0, 0] = 4
    tracks[-2:, 0, 0] = 4
    audio = np.full((frames, 1, hop), 0.5, np.float32)
    clock.input_samples = frames * hop
    clock.finished_input = True
    sink.process(audio=audio, tracks=tracks)
    sink.stop()
    path = tmp_path / "sep" / "source_4.wav"
    a, _ = sf.read(path, dtype="float32")
    expected = np.zeros(frames * hop, np.float32)
    expected[:2 * hop] = expected[-2 * hop:] = 0.5
    np.testing.assert_array_equal(a, expected)
    if _holes_supported(tmp_path):
        assert path.stat().st_blocks * 512 < 0.2 * path.stat().st_size


def test_source_wavs_an_id_gone_long_is_closed_and_reopened_when_it_comes_back(tmp_path, monkeypatch):
    from flowears.blocks.io import sinks

    monkeypatch.setattr(sinks, "IDLE_CLOSE", 0.001)   # 8 samples at 8 kHz
    clock = Clock()
    meta = StreamMeta(sample_rate=8000.0, hop=2, delay=0)
    sink = SourceWavs(dir="sep")
    sink.start(_ctx("sep", meta, {"S": 1, "H": 2}, tmp_path, clock))
    audio = np.arange(2 * 20, dtype=np.float32).reshape(20, 1, 2) / 100
    tracks = np.full((20, 1, 5), -1.0)
    tracks[0:2, 0, 0] = 6      # id 6 at frames 0-1, away 12 frames (24 samples > 8), back at 14-15
    tracks[14:16, 0, 0] = 6
    tracks[5:7, 0, 0] = 8      # id 8 at frames 5-6 only
    clock.input_samples = 40
    sink.process(audio=audio[:10], tracks=tracks[:10])
    assert 6 not in sink._files and 8 in sink._files          # 6 gone 16 samples, 8 only 6
    sink.process(audio=audio[10:15], tracks=tracks[10:15])
    assert 6 in sink._files and 8 not in sink._files          # 6 is back in its file
    clock.finished_input = True
    sink.process(audio=audio[15:], tracks=tracks[15:])
    sink.stop()
    assert sorted(p.name for p in (tmp_path / "sep").iterdir()) == ["source_6.wav", "source_8.wav"]
    a, _ = sf.read(tmp_path / "sep" / "source_6.wav", dtype="float32")
    b, _ = sf.read(tmp_path / "sep" / "source_8.wav", dtype="float32")
    flat = audio.reshape(-1)
    want_a = np.zeros(40, np.float32)
    want_a[0:4], want_a[28:32] = flat[0:4], flat[28:32]
    want_b = np.zeros(40, np.float32)
    want_b[10:14] = flat[10:14]
    np.testing.assert_array_equal(a, want_a)
    np.testing.assert_array_equal(b, want_b)
