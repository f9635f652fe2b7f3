"""The sinks' batch writers give what the frame-by-frame ones gave: the same JSON text, the same samples."""

import json
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from flowears.block import Clock, RunContext, StreamMeta
from flowears.blocks.io import JsonlSink, SourceWavs
from flowears.blocks.io.sinks import format_frame, format_lines

T0, DT = -0.005, 512 / 48000


def reference_lines(kind, data, frame0=0, t0=T0):
    """The sink's original encoding: one json.dumps of round()ed fields per frame."""
    return "".join(json.dumps({"frame": frame0 + i, "t": round(t0 + (frame0 + i) * DT, 6),
                               **format_frame(kind, data[i])}) + "\n" for i in range(data.shape[0]))


def awkward_values(rng, shape):
    """Values that stress the rounding and the text: ties, tiny, negative zero, round numbers, big."""
    pool = np.array([0.0, -0.0, 1.0, -1.0, 0.5, 1e-7, -1e-7, 5e-7, 4.9999e-7, 5.0001e-7, 1.5e-5, -2.5e-6,
                     9.99e-5, 9.99995e-5, 1e-4, 0.1234565, 0.0000005, 0.25, 0.1, 100.0, 123456.123456,
                     999999.9999995, 3e8, 0.0005, -0.0005, 2.0 / 3.0, 1.0000001, -1.0000001])
    pick = rng.choice(pool, size=shape)
    uniform = rng.uniform(-1, 1, size=shape) * 10.0 ** rng.integers(-8, 3, size=shape)
    return np.where(rng.random(shape) < 0.5, pick, uniform)


@pytest.mark.parametrize("seed", range(6))
def test_potentials_text_is_the_json_dumps_text(seed):
    rng = np.random.default_rng(seed)
    data = awkward_values(rng, (50, 4, 5)).astype(np.float32 if seed % 2 else np.float64)
    assert format_lines("potentials", data, 7, T0, DT) == reference_lines("potentials", data, 7)


@pytest.mark.parametrize("seed", range(6))
def test_tracks_text_is_the_json_dumps_text(seed):
    rng = np.random.default_rng(seed)
    data = awkward_values(rng, (50, 6, 5))
    data[..., 0] = np.where(rng.random((50, 6)) < 0.4, -1.0, rng.integers(0, 300, (50, 6)))
    data[3] = -1.0                                    # a frame without any source
    text = format_lines("tracks", data, 0, T0, DT)
    assert text == reference_lines("tracks", data)
    for line in text.splitlines():
        json.loads(line)


def test_values_the_fast_path_cannot_write_fall_back_to_json():
    data = np.zeros((2, 4, 5))
    data[1, 2, 3] = np.nan
    assert format_lines("potentials", data, 0, T0, DT) is None
    data[1, 2, 3] = 2e9
    assert format_lines("potentials", data, 0, T0, DT) is None
    assert format_lines("potentials", np.zeros((0, 4, 5)), 0, T0, DT) == ""


def _ctx(block_id, meta, sizes, out, clock, kinds=None):
    return RunContext(block_id, {k: meta for k in ("audio", "tracks", "data")}, {}, sizes, 0, Path(out), clock,
                      input_kinds=kinds or {})


def test_jsonl_sink_same_file_for_any_batch_with_nan_frames(tmp_path):
    rng = np.random.default_rng(3)
    data = awkward_values(rng, (40, 4, 5))
    data[17, 1, 4] = np.nan                            # that batch goes through json.dumps
    meta = StreamMeta(sample_rate=48000, hop=512, frame_length=1024, delay=752)
    t0 = (512 - 1024 / 2 - 752) / 48000
    for batch in (1, 6, 40):
        sink = JsonlSink(path=f"p{batch}.jsonl")
        sink.start(_ctx("p", meta, {}, tmp_path, Clock(), {"data": "potentials"}))
        for i in range(0, 40, batch):
            sink.process(data=data[i:i + batch])
            sink.process(data=data[:0])               # an empty batch writes nothing
        sink.stop()
        text = (tmp_path / f"p{batch}.jsonl").read_text()
        assert text == reference_lines("potentials", data, 0, t0)
        assert "NaN" in text.splitlines()[17]


def test_source_wavs_batches_write_what_frames_write(tmp_path):
    """Ids appearing, leaving, coming back, changing slots; a delay and the input's end mid-batch."""
    rng = np.random.default_rng(1)
    t, s, h, delay = 60, 3, 4, 6
    total = (t - 3) * h - delay - 5                   # input samples: the input ends inside a late frame
    audio = rng.standard_normal((t, s, h)).astype(np.float32)
    tracks = np.full((t, s, 5), -1.0)
    tracks[2:20, 0, 0] = 4
    tracks[25:40, 0, 0] = 4                            # id 4 comes back after a gap
    tracks[10:30, 2, 0] = 8
    tracks[30:45, 1, 0] = 8                            # id 8 moves to a lower slot
    tracks[46:, 1, 0] = 11
    meta = StreamMeta(sample_rate=8000.0, hop=h, delay=delay)
    # expected: frame l's hop is input samples [l h - delay, (l + 1) h - delay), kept within [0, total)
    want = {sid: np.zeros(total, np.float32) for sid in (4, 8, 11)}
    for l in range(t):
        for slot in range(s):
            sid = int(tracks[l, slot, 0])
            if sid >= 0:
                lo, hi = l * h - delay, (l + 1) * h - delay
                a, b = max(lo, 0), min(hi, total)
                if a < b:
                    want[sid][a:b] = audio[l, slot, a - lo:b - lo]
    for batch in (1, 7, t):
        clock = Clock()
        sink = SourceWavs(dir=f"b{batch}")
        sink.start(_ctx("w", meta, {"S": s, "H": h}, tmp_path, clock))
        for t0 in range(0, t, batch):
            clock.input_samples = min(total, (t0 + batch) * h)
            clock.finished_input = (t0 + batch) * h >= total + delay
            sink.process(audio=audio[t0:t0 + batch], tracks=tracks[t0:t0 + batch])
        sink.stop()
        for sid, w in want.items():
            got, rate = sf.read(tmp_path / f"b{batch}" / f"source_{sid}.wav", dtype="float32")
            assert rate == 8000
            np.testing.assert_array_equal(got, w, err_msg=f"batch {batch}, id {sid}")
