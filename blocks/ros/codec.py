"""Audio samples to and from the ``data`` bytes of audio messages (interleaved, little endian)."""

from __future__ import annotations

import numpy as np

# format name of audio_utils/AudioFrame -> (little-endian dtype, full scale)
FORMATS: dict[str, tuple[str, float]] = {
    "signed_16": ("<i2", 32768.0),
    "signed_32": ("<i4", 2147483648.0),
    "float": ("<f4", 1.0),
    "double": ("<f8", 1.0),
}


def encode(samples: np.ndarray, fmt: str) -> bytes:
    """Interleaved bytes of ``samples``.

    Parameters
    ----------
    samples : numpy.ndarray
        ``(n, C)`` float32, full scale 1 (integer formats clip at full scale).
    fmt : str
        A key of :data:`FORMATS`.
    """
    dtype, scale = FORMATS[fmt]
    if scale == 1.0:
        return np.ascontiguousarray(samples, dtype).tobytes()
    # round to nearest, and saturate rather than wrap around; in float64, where 2**31 - 1 is exact
    scaled = np.rint(np.asarray(samples, np.float64) * scale)
    return np.clip(scaled, -scale, scale - 1.0).astype(dtype).tobytes()


def decode(data: bytes, fmt: str, channels: int) -> np.ndarray:
    """``(n, channels)`` float32 samples of interleaved ``data``.

    Raises
    ------
    ValueError
        An unknown format, or a byte count that is not a whole number of frames.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r} is not read by flowears (one of {', '.join(FORMATS)})")
    dtype, scale = FORMATS[fmt]
    width = np.dtype(dtype).itemsize * channels
    if len(data) % width:
        raise ValueError(f"{len(data)} bytes of {fmt} audio are not a whole number of {channels}-channel samples")
    x = np.frombuffer(data, dtype).reshape(-1, channels)
    return x.astype(np.float32) if scale == 1.0 else (x * np.float32(1.0 / scale)).astype(np.float32)
