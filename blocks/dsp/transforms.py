"""The STFT's steps as plain functions: framing, windowing, FFT, inverse FFT, overlap-add.

``dsp.Stft`` / ``dsp.Istft`` and the granular ``dsp.Window``, ``dsp.Fft``, ``dsp.Ifft``,
``dsp.OverlapAdd`` all call these, so the fused and the composed transforms are one implementation
and give the same bits.  Every function here is batch-invariant: a frame's values do not depend on
which other frames share its call.

Layout: frame-major arrays ``(T, M, ...)`` on edges; the forward functions work channel-major
``(M, T, ...)`` (each channel's samples contiguous) and the blocks hand out transposed views.
"""

from __future__ import annotations

import numpy as np

# numpy.fft, not scipy.fft: the same pocketfft (the same bits, tests/blocks/dsp checks it) without the third
# of a second scipy.fft takes to import

CHUNK = 8   # frames per forward FFT call: the float64 work arrays (M x CHUNK x N) stay in the L2 cache


def frame_stream(history: np.ndarray, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames of ``N`` samples, one ending at each new hop.

    Frame ``l`` of the call covers the last ``N - H`` samples before its hop and the hop itself:
    with ``history`` zeros at the start, frame ``l`` of the stream is input samples
    ``[(l+1) H - N, (l+1) H)``.

    Parameters
    ----------
    history : numpy.ndarray
        ``(M, N - H)`` float32, the samples carried from the previous call.
    samples : numpy.ndarray
        ``(T, M, H)`` float32, T >= 1 new hops.

    Returns
    -------
    frames : numpy.ndarray
        ``(M, T, N)`` float32, a read-only strided view (frames overlap in memory).
    history : numpy.ndarray
        ``(M, N - H)`` float32, the samples to carry into the next call.
    """
    t, m, h = samples.shape
    keep = history.shape[1]
    # One contiguous signal of the history plus the new hops, then strided frames over it.
    signal = np.empty((m, keep + t * h), np.float32)
    signal[:, :keep] = history
    signal[:, keep:].reshape(m, t, h)[...] = samples.transpose(1, 0, 2)
    s0, s1 = signal.strides
    # as_strided's view, built directly (as_strided costs more than the rest of this function at T = 1)
    frames = np.ndarray((m, t, keep + h), np.float32, buffer=signal, strides=(s0, h * s1, s1))
    frames.flags.writeable = False
    return frames, signal[:, signal.shape[1] - keep:].copy()


def window_frames(frames: np.ndarray, window: np.ndarray) -> np.ndarray:
    """The window product of every frame, rounded to float32: ``w x``.

    Parameters
    ----------
    frames : numpy.ndarray
        ``(..., N)`` float32.
    window : numpy.ndarray
        ``(N,)`` float32.

    Returns
    -------
    numpy.ndarray
        ``(..., N)`` float32, a new array.
    """
    return np.multiply(frames, window, dtype=np.float32)


def rfft_frames(frames: np.ndarray, work: np.ndarray, window: np.ndarray | None = None) -> np.ndarray:
    """One-sided spectra of float32 frames, optionally windowed first: ``X = rfft(w x)``.

    The window product is rounded to float32 (as for float32 frames), stored as float64: the
    double-precision FFT of exactly those values, cast to complex64, is what ``numpy.fft.rfft``
    gives for float32 input (it computes in double), about twice as fast.  ``CHUNK`` frames at a
    time, so that the double-precision arrays stay in the processor's cache.

    Parameters
    ----------
    frames : numpy.ndarray
        ``(M, T, N)`` float32, any strides.
    work : numpy.ndarray
        ``(M, CHUNK, N)`` float64 scratch (overwritten).
    window : numpy.ndarray, optional
        ``(N,)`` float32 analysis window; None when the frames are windowed already.

    Returns
    -------
    numpy.ndarray
        ``(M, T, N // 2 + 1)`` complex64, channel-major.
    """
    m, t, n = frames.shape
    spectra = np.empty((m, t, n // 2 + 1), np.complex64)
    for lo in range(0, t, CHUNK):
        hi = min(t, lo + CHUNK)
        buf = work[:, :hi - lo]
        if window is None:
            np.copyto(buf, frames[:, lo:hi])                    # float32 -> float64: exact
        else:
            np.multiply(frames[:, lo:hi], window, out=buf, dtype=np.float32)
        np.copyto(spectra[:, lo:hi], np.fft.rfft(buf, axis=-1), casting="same_kind")
    return spectra


def irfft_frames(spectra: np.ndarray, n: int) -> np.ndarray:
    """Inverse FFT of one-sided spectra: ``(..., K)`` to ``(..., N)`` float32.

    complex64 is transformed in single precision, and each row's values do not depend on the other rows
    of the call; other dtypes are transformed in double and rounded to float32.
    """
    if spectra.dtype != np.complex64:
        return np.fft.irfft(spectra, n=n, axis=-1).astype(np.float32)
    return np.fft.irfft(spectra, n=n, axis=-1)


def zero_spectrum_is_zero_frame(n: int, synthesis: np.ndarray | None = None) -> bool:
    """Whether an all-+0 spectrum gives +0.0 everywhere (pocketfft does), synthesis-windowed or not.

    Only then may :func:`live_rows` skip the empty rows: adding +0.0 to a sum that starts from +0.0
    changes no bit.
    """
    frame = np.fft.irfft(np.zeros((1, n // 2 + 1), np.complex64), n=n, axis=-1)[0]
    if synthesis is not None:
        frame = frame * synthesis
    return not frame.view(np.uint32).any()


def live_rows(spectra: np.ndarray) -> np.ndarray | None:
    """Flat indices (``frame * C + row``) of the rows of ``(T, C, K)`` spectra that are not all +0.

    Returns None (transform every row) for other dtypes than complex64 and when more than three
    quarters are live: then skipping costs more than it saves.  A -0 row is live (its bits differ).
    """
    t, c, k = spectra.shape
    if spectra.dtype != np.complex64:
        return None
    rows = np.ascontiguousarray(spectra).reshape(t * c, k)
    live = np.flatnonzero(rows.view(np.uint64).any(axis=1))   # any bit set: not an empty slot's +0 spectrum
    return None if live.size > 0.75 * t * c else live


def overlap_add(parts: np.ndarray, carry: np.ndarray, t: int, rows: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Overlap-add synthesis-windowed frames at hop ``H``: one hop of samples out per frame in.

    Output hop ``s`` is the sum over ``i`` of frame ``(s - i)``'s segment ``i``, summed oldest first
    (``i = k-1`` down to 0, ``k = N / H``) onto zeros and the carried partial sums, as it would be
    one frame at a time: bit-identical for any T.  Channel-major, so that each channel's samples
    are contiguous (as the sinks write them).

    Parameters
    ----------
    parts : numpy.ndarray
        ``(T, C, N)`` float32 synthesis-windowed frames; or, with ``rows``, ``(R, N)`` the frames of
        those rows only (every other frame is +0.0 and adds nothing).
    carry : numpy.ndarray
        ``(C, N - H)`` float32 partial sums carried from the previous call.
    t : int
        Frames in the call, T.
    rows : numpy.ndarray, optional
        ``(R,)`` flat indices ``frame * C + channel`` of the rows of ``parts``.

    Returns
    -------
    samples : numpy.ndarray
        ``(T, C, H)`` float32, a view of channel-major memory.
    carry : numpy.ndarray
        ``(C, N - H)`` float32, the partial sums to carry on.
    """
    c, keep = carry.shape
    n = parts.shape[-1]
    h = n - keep
    k = n // h
    out = np.zeros((c, t + k - 1, h), np.float32)
    out[:, : k - 1] = carry.reshape(c, k - 1, h)
    if rows is None:
        segments = parts.reshape(t, c, k, h)
        for i in reversed(range(k)):
            out[:, i: i + t] += segments[:, :, i].transpose(1, 0, 2)
    else:
        frame, row = np.divmod(rows, c)
        segments = parts.reshape(-1, k, h)
        for i in reversed(range(k)):
            out[row, frame + i] += segments[:, i]
    return out[:, :t].transpose(1, 0, 2), out[:, t:].reshape(c, keep).copy()
