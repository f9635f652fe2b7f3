"""The WebSocket's binary updates: the frames' arrays and a JSON header, read back as written."""

from __future__ import annotations

import io
import wave

import numpy as np

from flowears.monitor.wire import AUDIO, audio_message, frames_arrays, read_update, update_message


def test_an_update_holds_the_frames_asked_for_across_batches():
    rng = np.random.default_rng(0)
    batches = [(0, rng.random((4, 3, 5)), rng.random((4, 2, 5)).astype(np.float32)),
               (4, rng.random((5, 3, 5)), rng.random((5, 2, 5)).astype(np.float32))]
    first, n, tracks, pots = frames_arrays(batches, 2, 3, 2)
    assert (first, n) == (2, 7) and tracks.dtype == np.float32
    np.testing.assert_array_equal(tracks, np.concatenate([batches[0][1][2:], batches[1][1]]).astype(np.float32))
    np.testing.assert_array_equal(pots, np.concatenate([batches[0][2][2:], batches[1][2]]))
    for head in ({"type": "update", "state": {"elapsed": 1.5}}, {"type": "update", "state": {}, "tuning": ["é"]}):
        header = {**head, "frames": {"first": first, "count": n, "S": 3, "Q": 2, "t0": 0.0, "dt": 0.01}}
        got_header, got_tracks, got_pots = read_update(update_message(header, tracks, pots))
        assert got_header == header
        np.testing.assert_array_equal(got_tracks, tracks)
        np.testing.assert_array_equal(got_pots, pots)
    assert frames_arrays(batches, 9, 3, 2)[1] == 0       # nothing new
    assert frames_arrays([(0, None, batches[0][2])], 0, 0, 2)[2].shape == (4, 0, 5)


def test_an_audio_message_is_a_whole_wav_file():
    samples = np.sin(np.arange(4800) / 10.0).astype(np.float32) * 0.5
    message = audio_message(samples, 48000.0)
    assert message[0] == AUDIO
    with wave.open(io.BytesIO(message[1:])) as w:
        assert (w.getframerate(), w.getnchannels(), w.getsampwidth(), w.getnframes()) == (48000, 1, 2, 4800)
        pcm = np.frombuffer(w.readframes(4800), "<i2")
    np.testing.assert_allclose(pcm / 32767.0, samples, atol=1 / 32767)
