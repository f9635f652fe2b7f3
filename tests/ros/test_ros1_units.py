"""The generation-neutral parts of the ros blocks, without a bus: sample codecs, the timeline of received
messages, the queue to the graph, stamps and rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowears.blocks.ros.codec import FORMATS, decode, encode
from flowears.blocks.ros.receive import ChunkQueue, Reassembler
from flowears.blocks.ros.stamps import FrameStamps
from flowears.blocks.ros.tracks import frame_messages, quaternion_rpy, quaternion_towards


def _flat(items: list) -> np.ndarray:
    return np.concatenate([np.zeros((i, 1), np.float32) if isinstance(i, int) else i for i in items])


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_ros1_codec_round_trip(fmt: str) -> None:
    x = np.array([[0.0, -1.0], [0.5, 0.999], [-0.25, 2.0]], np.float32)
    got = decode(encode(x, fmt), fmt, 2)
    want = np.clip(x, -1.0, 1.0) if fmt.startswith("signed") else x
    assert got.dtype == np.float32 and got.shape == x.shape
    assert np.allclose(got, want, atol=1.0 / 32768 if fmt == "signed_16" else 1e-7)
    with pytest.raises(ValueError, match="not a whole number"):
        decode(encode(x, fmt)[:-1], fmt, 2)


def test_ros1_reassembler_fills_gaps_and_reorders_by_stamp() -> None:
    rate, n = 1000.0, 10
    asm = Reassembler(rate, 1, window=25)
    msg = {k: np.full((n, 1), k + 1, np.float32) for k in range(8)}
    stamp = {k: 5_000_000_000 + k * 10_000_000 for k in range(8)}      # 10 ms a message
    out = []
    for k in (0, 2, 1, 4, 6, 7):                                       # 1 late but in the window, 3 and 5 lost
        out += asm.push(stamp[k], msg[k])
    out += asm.flush()
    got = _flat(out)[:, 0]
    want = np.repeat([1, 2, 3, 0, 5, 0, 7, 8], n)
    np.testing.assert_array_equal(got, want)
    c = asm.counts
    assert (c.messages, c.reordered, c.gaps, c.gap_samples, c.dropped, c.late) == (6, 1, 2, 20, 2, 0)
    assert asm.push(stamp[3], msg[3]) == [] and asm.counts.late == 1  # its place is silence already


def test_ros1_reassembler_takes_jittery_stamps_as_on_time() -> None:
    asm = Reassembler(1000.0, 1, window=0)
    out = []
    for k, jitter in enumerate((0, 3_000_000, -4_000_000, 1_000_000)):  # up to 4 samples off, messages of 10
        out += asm.push(k * 10_000_000 + jitter, np.full((10, 1), k, np.float32))
    assert len(_flat(out)) == 40 and asm.counts.gaps == 0 and asm.counts.late == 0


def test_ros1_queue_overrun_keeps_the_timeline() -> None:
    q = ChunkQueue(capacity=15, channels=1)
    q.put([np.ones((10, 1), np.float32), 5, np.full((10, 1), 2, np.float32)])   # the second does not fit
    assert (q.available, q.overruns, q.overrun_samples) == (25, 1, 10)
    got = q.take(25)[:, 0]
    np.testing.assert_array_equal(got, np.r_[np.ones(10), np.zeros(15)])
    q.put([np.full((4, 1), 3, np.float32)])
    assert q.take(10)[:, 0].tolist() == [3, 3, 3, 3]


def test_ros1_frame_stamps_follow_the_source_and_count_on_in_the_drain() -> None:
    fs = FrameStamps("wall", 48000.0, 480, offset=-960)                 # 20 ms back: a delayed stream
    t0 = 1_000_000_000_000
    first = fs.take(2, np.array([t0, t0 + 10_000_000]), now_ns=0)
    assert first == [t0 - 20_000_000, t0 - 10_000_000]
    drain = fs.take(2, np.zeros(2, np.int64), now_ns=0)                  # the scheduler's zero frames
    assert drain == [t0, t0 + 10_000_000]
    stream = FrameStamps("stream", 48000.0, 480, offset=0)
    assert stream.take(3, None, now_ns=123) == [0, 10_000_000, 20_000_000]


def test_ros1_rotations() -> None:
    for d in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0.6, -0.8, 0.0]):
        q = quaternion_towards(*d)
        x, y, z, w = q["x"], q["y"], q["z"], q["w"]
        axis = [1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)]
        assert np.allclose(axis, d, atol=1e-12), d
    q = quaternion_rpy(0.0, 0.0, math.pi / 2)
    assert np.allclose([q["x"], q["y"], q["z"], q["w"]], [0, 0, math.sqrt(0.5), math.sqrt(0.5)])


def test_ros1_frame_messages_keep_tracked_slots_only() -> None:
    frame = np.array([[-1, 0, 0, 0, 0], [4, 0.0, 1.0, 0.0, 0.75]], float)
    manyears, odas = frame_messages(frame, 9, {"stamp_ns": 5, "frame_id": "a"})
    assert manyears["sequence"] == 9 and len(manyears["tracked_sources"]) == 1
    s = manyears["tracked_sources"][0]
    assert s["source_id"] == 4 and s["longitude"] == 90.0 and s["latitude"] == 0.0 and s["source_energy"] == 0.75
    assert odas["sources"] == [{"id": 4, "x": 0.0, "y": 1.0, "z": 0.0, "activity": 0.75}]


@pytest.mark.parametrize("ppm", [-200, 200])
def test_ros1_reassembler_follows_a_drifting_publisher_clock(ppm: int) -> None:
    """Stamps from a clock 200 ppm off the sample rate (an hour of it: 0.72 s) stay on time, nothing dropped."""
    rate, n = 48000.0, 512
    asm = Reassembler(rate, 1, window=4800)
    x = np.zeros((n, 1), np.float32)
    period = n / rate * 1e9 * (1 + ppm * 1e-6)
    out = 0
    for k in range(20000):                          # 213 s: 43 ms of drift, 4 messages' worth
        out += sum(len(i) if not isinstance(i, int) else i for i in asm.push(round(k * period), x))
    c = asm.counts
    assert (c.gaps, c.late, out) == (0, 0, 20000 * n)
