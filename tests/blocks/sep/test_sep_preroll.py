"""sep.Preroll: the spectra and tracks come out ``time`` late, each track starting up to ``time`` early."""

import numpy as np
import pytest

from flowears.block import StreamMeta
from flowears.blocks.sep.preroll import Preroll, preroll_tracks
from flowears.testing import run_block

META = StreamMeta(sample_rate=16000.0, hop=160, frame_length=320)   # 100 frames a second
LOOK = 4                                                             # time 0.04 s


def tracks_of(frames: int, spans: list[tuple[int, int, int, int]]) -> np.ndarray:
    """``(frames, 3, 5)`` tracks: each span ``(slot, id, first, last + 1)`` at a direction of its own."""
    out = np.full((frames, 3, 5), -1.0)
    for slot, tid, a, b in spans:
        for f in range(a, b):
            out[f, slot] = (tid, 1.0, 0.0, 0.0, 0.5)
            out[f, slot, 1:4] = np.array([np.cos(0.01 * f + tid), np.sin(0.01 * f + tid), 0.0])
    return out


def run(tracks: np.ndarray, batch: int | None = None, time: float = LOOK / 100) -> dict[str, np.ndarray]:
    t = tracks.shape[0]
    rng = np.random.default_rng(1)
    spectra = (rng.normal(size=(t, 2, 5)) + 1j * rng.normal(size=(t, 2, 5))).astype(np.complex64)
    out = run_block(Preroll(time=time), {"spectra": spectra, "tracks": tracks}, META, batch=batch)
    out["spectra"] = spectra
    return out


def ids(tracks: np.ndarray, slot: int) -> list[int]:
    return tracks[:, slot, 0].astype(int).tolist()


def test_spectra_are_delayed_and_a_track_starts_early():
    tracks = tracks_of(30, [(1, 7, 10, 20)])
    out = run(tracks)
    assert np.array_equal(out["delayed"][LOOK:], out["spectra"][:-LOOK])
    assert not out["delayed"][:LOOK].any()                         # the stream starts with L frames of silence
    # output frame f is input frame f - L: the track, from input frames 10-19, now covers input frames 6-19
    got = out["prerolled"][LOOK:]
    assert ids(got, 1) == [-1] * 6 + [7] * 14 + [-1] * (30 - LOOK - 20)
    # the frames before it are at the direction it first appeared at, then it is the tracker's
    assert np.array_equal(got[6:10, 1], np.repeat(tracks[10:11, 1], 4, axis=0))
    assert np.array_equal(got[10:20, 1], tracks[10:20, 1])
    assert (got[:, [0, 2], 0] == -1).all()


def test_gaps_shorter_than_the_preroll_are_bridged():
    tracks = tracks_of(40, [(0, 3, 2, 10), (0, 3, 12, 20), (0, 3, 30, 35)])
    got = run(tracks)["prerolled"][LOOK:]
    # the gap of 2 frames is filled; of the gap of 10 frames only the last 4
    assert ids(got, 0)[:36] == [3] * 20 + [-1] * 6 + [3] * 9 + [-1]


def test_a_slot_held_by_another_track_is_not_taken_and_an_id_is_never_doubled():
    # slot 0: id 1 until frame 8, then id 2 from frame 10; id 5 in slot 1 reappears (synthetic) in slot 2
    tracks = tracks_of(30, [(0, 1, 0, 8), (0, 2, 10, 20), (1, 5, 0, 14), (2, 5, 16, 20)])
    got = run(tracks)["prerolled"][LOOK:]
    assert ids(got, 0)[:20] == [1] * 8 + [2] * 12                    # id 2 from frame 8, not over id 1
    # slot 2 takes id 5 only once slot 1 no longer holds it
    assert ids(got, 2)[:20] == [-1] * 14 + [5] * 6


@pytest.mark.parametrize("batch", [1, 3, 4, 5, 64])
def test_the_same_output_at_every_batch_size(batch):
    tracks = tracks_of(50, [(0, 1, 3, 12), (1, 2, 8, 9), (1, 4, 11, 40), (2, 6, 20, 23), (2, 6, 25, 50)])
    whole, parts = run(tracks), run(tracks, batch=batch)
    assert np.array_equal(whole["delayed"], parts["delayed"])
    assert np.array_equal(whole["prerolled"], parts["prerolled"])


def test_time_zero_passes_everything_through():
    tracks = tracks_of(12, [(0, 1, 3, 8)])
    out = run(tracks, time=0.0)
    assert np.array_equal(out["delayed"], out["spectra"])
    assert np.array_equal(out["prerolled"], tracks)


def test_the_delay_is_in_the_stream_metadata():
    assert Preroll(time=0.04).derive(META).delay == LOOK * 160
    assert Preroll(time=0.0).derive(META).delay == 0


def test_preroll_tracks_on_its_own():
    tracks = tracks_of(8, [(0, 9, 5, 8)])
    assert ids(preroll_tracks(tracks, 4, 4), 0) == [-1, 9, 9, 9]
    assert ids(preroll_tracks(tracks, 4, 1), 0) == [-1, -1, -1, -1]


def test_batches_of_changing_sizes_in_one_run():
    # a live run mixes one-frame calls with longer ones (the drain at the end): the state carries across
    tracks = tracks_of(80, [(0, 1, 3, 12), (1, 2, 8, 9), (1, 4, 11, 40), (2, 6, 20, 23), (2, 6, 25, 70)])
    whole = run(tracks)
    block = Preroll(time=LOOK / 100)
    block.start(type("Ctx", (), {"meta": META})())
    spectra = whole["spectra"]
    got_s, got_t, at = [], [], 0
    for size in [1, 1, 2, 1, 7, 1, 1, 3, 1, 6, 1, 1, 1, 5, 1, 30] + [1] * 17:
        part = block.process(spectra[at:at + size], tracks[at:at + size])
        got_s.append(part["delayed"])
        got_t.append(part["prerolled"])
        at += size
    assert at == 80
    assert np.array_equal(np.concatenate(got_s), whole["delayed"])
    assert np.array_equal(np.concatenate(got_t), whole["prerolled"])
