"""Delay-and-sum beamforming towards each tracked source: the simplest alternative to GSS."""

from __future__ import annotations

import numpy as np

from flowears.arrays import SPEED_OF_SOUND, MicArray
from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.blocks.geometry import NearField, near_field_problems
from flowears.blocks.sep.steering import Steering, array_from, check_stream
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Out, SourceSpectra, Spectra, Tracks


def delay_and_sum(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Steer towards each direction: ``Y_s = a_s^H X / M`` (unit gain towards the source).

    Parameters
    ----------
    x : numpy.ndarray
        ``(M, K)`` microphone spectra.
    a : numpy.ndarray
        ``(S, M, K)`` steering vectors.

    Returns
    -------
    numpy.ndarray
        ``(S, K)`` complex64.
    """
    return ((np.conj(a) * x).sum(axis=1) * np.float32(1 / x.shape[0])).astype(np.complex64)


class DelayAndSum(Block):
    """Delay-and-sum beamformer per tracked source; same ports as ``sep.Gss``.

    No adaptation: each output aligns the microphones on its source's direction and
    averages them. Interference is only attenuated by the array's directivity, so it
    is a baseline and a cheap fallback rather than a separator.
    """

    cost = 1.5  # relative CPU per frame, for flowears.stages

    spectra = In(Spectra("M", "K"), doc="microphone spectra (from dsp.Stft)")
    tracks = In(Tracks("S"), doc="tracked sources: the directions to steer to")
    separated = Out(SourceSpectra("S", "K"), doc="beamformed source spectra, slot order of the tracks")

    array = Param(MicArray, default=None, doc="microphone geometry; default: the array carried by the stream")
    speed_of_sound = Param(float, default=SPEED_OF_SOUND, gt=0, unit="m/s", doc="speed of sound")
    near_field = Uses(NearField)   # the localizers' steering model: one line of the graph sets both

    def derive(self, meta: StreamMeta) -> StreamMeta:
        check_stream(meta, self.type_name)
        near_field_problems(self.near_field, array_from(self.array, meta, self.type_name))
        return meta

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        # M of the block's own array, so that the checker compares it with the spectra's channels
        return {"M": self.array.count} if self.array is not None else {}

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        arr = array_from(self.array, meta, self.type_name)
        if arr.count != ctx.sizes["M"]:
            raise BlockError(f"{self.type_name}: the array {arr.name} has {arr.count} microphones but the "
                             f"spectra have M={ctx.sizes['M']}")
        self._steer = Steering(arr.positions, meta.sample_rate, meta.frame_length, self.speed_of_sound,
                               self.near_field)
        self._nyquist = meta.frame_length % 2 == 0

    def process(self, spectra: np.ndarray, tracks: np.ndarray) -> dict[str, np.ndarray]:
        t_total, s = tracks.shape[0], tracks.shape[1]
        out = np.zeros((t_total, s, spectra.shape[2]), np.complex64)
        x = np.asarray(spectra, np.complex64)
        for t in range(t_total):
            act = np.flatnonzero(tracks[t, :, 0] >= 0)
            if act.size:
                out[t, act] = delay_and_sum(x[t], self._steer.vectors(tracks[t, act, 1:4]))
        out[:, :, 0] = out[:, :, 0].real
        if self._nyquist:
            out[:, :, -1] = out[:, :, -1].real
        return {"separated": out}
