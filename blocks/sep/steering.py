"""Steering vectors (the library's one propagation model) and the track-slot bookkeeping of the separators."""

from __future__ import annotations

import numpy as np

from flowears.arrays import SPEED_OF_SOUND, MicArray
from flowears.block import BlockError, StreamMeta
from flowears.blocks.geometry import NearField, centroid

_BLOCK = 32  # bins per block of the two-level phase table


class Steering:
    """Steering vectors ``a_m(k)`` of an array, laid out source-major with bins last.

    The paths come from :func:`flowears.blocks.geometry.path_lengths`, the propagation model the
    localizers use, with its reference point (the microphones' centroid) and its ``near_field``
    (plane waves, or point sources at ``source_distance`` from the centroid). A path ``d_m`` metres
    longer than the centroid's delays microphone ``m`` by ``d_m fs / c`` samples; with the contract's
    STFT (``X = rfft(w x)``) that multiplies bin ``k`` by ``exp(-j omega_k d_m / c)``,
    ``omega_k = 2 pi k fs / N``, so a unit-gain beamformer outputs the source as it would be heard at
    the centroid. Delays are fractional (no rounding to whole samples).

    Parameters
    ----------
    positions : numpy.ndarray
        ``(M, 3)`` microphone positions, metres.
    sample_rate : float
        Hz.
    frame_length : int
        FFT size N; ``K = N // 2 + 1`` bins.
    c : float
        Speed of sound, m/s.
    near_field : NearField, optional
        The propagation model (default: plane waves).
    """

    def __init__(self, positions: np.ndarray, sample_rate: float, frame_length: int,
                 c: float = SPEED_OF_SOUND, near_field: NearField | None = None) -> None:
        self.positions = np.asarray(positions, dtype=np.float64)
        self.near_field = near_field if near_field is not None else NearField()
        self.m = self.positions.shape[0]
        # path_lengths' constants, once: the microphones from the centroid and the source distance
        self._rel = self.positions - centroid(self.positions)
        self._r = self.near_field.source_distance
        self.k = frame_length // 2 + 1
        # Phase per bin and per metre of path. exp(-j w_k d) for k = 32 i + j is computed as
        # exp(-j 32 i w_1 d) exp(-j j w_1 d): 48 sines and cosines per microphone instead of K.
        self._w1 = 2 * np.pi * sample_rate / (frame_length * c)
        n_hi = -(-self.k // _BLOCK)
        self._grid = np.concatenate([np.arange(n_hi) * float(_BLOCK), np.arange(_BLOCK)]).astype(np.float32)
        self._n_hi = n_hi

    def vectors(self, directions: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Steering vectors for S directions.

        Parameters
        ----------
        directions : numpy.ndarray
            ``(S, 3)`` directions (normalised here; a zero vector gives all ones).
        out : numpy.ndarray, optional
            complex64 array that receives the result, ``(S, M, K)`` or with the S directions split over
            several leading axes (any strides).

        Returns
        -------
        numpy.ndarray
            ``(S, M, K)`` complex64, unit-magnitude entries.
        """
        d = np.asarray(directions, dtype=np.float64)
        norm = np.sqrt(np.add.reduce(d * d, axis=-1, keepdims=True))       # np.linalg.norm's operations
        some = norm > 0
        if some.all():
            d = d / norm
        else:
            d = np.divide(d, norm, out=np.zeros_like(d), where=some)
        path = self._paths(d)                                               # (S, M) metres behind the centroid
        if not some.all():
            path *= some                                                    # no direction: no delay
        theta = (path * -self._w1).astype(np.float32)                       # phase step per bin, rad
        angle = theta[:, :, None] * self._grid                            # float32: ~1e-5 rad at 500 rad
        table = np.empty(angle.shape, np.complex64)
        np.cos(angle, out=table.real)
        np.sin(angle, out=table.imag)
        n_hi = self._n_hi
        full = (table[:, :, :n_hi, None] * table[:, :, None, n_hi:]).reshape(d.shape[0], self.m, -1)
        if out is None:
            return np.ascontiguousarray(full[:, :, : self.k])
        out[...] = full[:, :, : self.k].reshape(out.shape)
        return out


    def _paths(self, u: np.ndarray) -> np.ndarray:
        """:func:`~flowears.blocks.geometry.path_lengths` of unit vectors ``u`` ``(S, 3)`` to this array (its
        operations, with the constants computed once)."""
        if self._r is None:
            return -(u @ self._rel.T)
        diff = (self._r * u)[..., None, :] - self._rel
        return np.sqrt(np.add.reduce(diff * diff, axis=-1)) - self._r


def array_from(block_array: MicArray | None, meta: StreamMeta, who: str) -> MicArray:
    """The block's array parameter, else the stream's array; a clear error when neither is set."""
    arr = block_array if block_array is not None else meta.array
    if arr is None:
        raise BlockError(f"{who}: no microphone array: set its 'array' parameter (e.g. cube8) or use a source "
                         "that carries one")
    return arr


def check_stream(meta: StreamMeta, who: str) -> None:
    """Raise when the spectra do not come with a sample rate and frame length."""
    if meta.sample_rate is None or meta.frame_length is None:
        raise BlockError(f"{who}: the spectra have no sample rate or frame length; connect the output of a "
                         "dsp.Stft")


def slot_changes(ids: np.ndarray, previous: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which track slots hold a new source and which are occupied.

    Parameters
    ----------
    ids : numpy.ndarray
        ``(S,)`` track ids this frame (-1: empty slot).
    previous : numpy.ndarray
        ``(S,)`` ids of the previous frame.

    Returns
    -------
    new, active : numpy.ndarray
        ``(S,)`` bool each: slots whose id appeared or changed, and slots holding a source.
    """
    active = ids >= 0
    return active & (ids != previous), active


def slot_runs(ids: np.ndarray) -> list[tuple[int, int]]:
    """Runs of consecutive frames with the same track ids in every slot.

    Parameters
    ----------
    ids : numpy.ndarray
        ``(T, S)`` track ids per frame (-1: empty slot).

    Returns
    -------
    list of (int, int)
        ``[t0, t1)`` frame ranges covering ``0..T``: within one, no slot starts or ends a source,
        so the separation blocks keep the occupied slots' state gathered and step them together.
    """
    t_total = ids.shape[0]
    if t_total <= 1:   # none, or one frame (live runs): no comparison to make
        return [(0, 1)] if t_total else []
    cut = (np.flatnonzero(np.any(ids[1:] != ids[:-1], axis=1)) + 1).tolist()
    return list(zip([0, *cut], [*cut, t_total]))
