"""What goes over the monitor's WebSocket: binary messages, one kind byte first.

An update (kind 1, ten a second) is a little JSON header and the frames' arrays as they are::

    u8 1 | u32 n (little-endian) | n bytes of UTF-8 JSON | zero padding to a multiple of 4 |
    float32 tracks (count, S, 5) | float32 potentials (count, Q, 5)

The header holds ``{"type": "update", "state": ..., "frames": {"first", "count", "S", "Q", "t0", "dt"}}``
and, when there are new ones, ``"tuning"`` and ``"refused"``.  Frame ``first + i`` is at
``t0 + (first + i) dt`` seconds; a track slot with id -1 is empty.  Sending the arrays' bytes costs a
copy, where JSON of the same frames cost a Python object per number: a tenth of the server's time.

Audio (kind 2) is a whole 16-bit mono WAV file of the listened source, which the browser decodes.
"""

from __future__ import annotations

import io
import json
import struct
import wave
from typing import Any

import numpy as np

UPDATE, AUDIO = 1, 2


def frames_arrays(batches: list, since: int, slots: int, count: int) -> tuple[int, int, np.ndarray, np.ndarray]:
    """The frames from ``since`` on of the hub's batches, as two float32 arrays.

    Parameters
    ----------
    batches : list of (int, numpy.ndarray or None, numpy.ndarray or None)
        ``(first frame, tracks (T, S, 5), potentials (T, Q, 5))``, in order.
    since : int
        The first frame wanted.
    slots, count : int
        S and Q (0 when the graph has no such port).

    Returns
    -------
    first, n : int
        The first frame returned and how many.
    tracks, potentials : numpy.ndarray
        ``(n, S, 5)`` and ``(n, Q, 5)`` float32.
    """
    tracks, pots, first = [], [], None
    for frame0, tr, po in batches:
        lo = max(0, since - frame0)
        t = (tr if tr is not None else po).shape[0] - lo
        if t <= 0:
            continue
        first = frame0 + lo if first is None else first
        tracks.append(tr[lo:] if tr is not None else np.zeros((t, slots, 5)))
        pots.append(po[lo:] if po is not None else np.zeros((t, count, 5)))
    if first is None:
        return since, 0, np.zeros((0, slots, 5), np.float32), np.zeros((0, count, 5), np.float32)
    tr_all = np.concatenate(tracks).astype(np.float32)
    po_all = np.concatenate(pots).astype(np.float32)
    return first, tr_all.shape[0], tr_all, po_all


def update_message(header: dict[str, Any], tracks: np.ndarray, pots: np.ndarray) -> bytes:
    """An update: the JSON ``header`` (strict JSON, no NaN) and the frames' float32 arrays."""
    head = json.dumps(header, allow_nan=False, separators=(",", ":")).encode()
    pad = -(5 + len(head)) % 4
    return b"".join([struct.pack("<BI", UPDATE, len(head)), head, b"\0" * pad,
                     np.ascontiguousarray(tracks, "<f4").tobytes(), np.ascontiguousarray(pots, "<f4").tobytes()])


def audio_message(samples: np.ndarray, rate: float) -> bytes:
    """``(n,)`` float samples as kind 2: a complete 16-bit mono WAV file."""
    pcm = (np.clip(samples, -1.0, 1.0) * 32767.0).astype("<i2")
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(round(rate)))
        w.writeframes(pcm.tobytes())
    return bytes([AUDIO]) + buf.getvalue()


def read_update(message: bytes) -> tuple[dict, np.ndarray, np.ndarray]:
    """The header and arrays of an update (what the page does, for Python clients and tests)."""
    kind, n = struct.unpack_from("<BI", message)
    if kind != UPDATE:
        raise ValueError(f"not an update message (kind {kind})")
    header = json.loads(message[5:5 + n])
    f = header["frames"]
    at = 5 + n + (-(5 + n) % 4)
    size = f["count"] * f["S"] * 5
    tracks = np.frombuffer(message, "<f4", size, at).reshape(f["count"], f["S"], 5)
    pots = np.frombuffer(message, "<f4", f["count"] * f["Q"] * 5, at + 4 * size).reshape(f["count"], f["Q"], 5)
    return header, tracks, pots
