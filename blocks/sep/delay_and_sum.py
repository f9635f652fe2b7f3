"""Delay-and-sum beamforming towards each tracked source: the simplest alternative to GSS."""

from __future__ import annotations

import numpy as np

from flowears.block import RunContext
from flowears.blocks.sep.base import Separator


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


class DelayAndSum(Separator):
    """Delay-and-sum beamformer per tracked source; same ports as ``sep.Gss``.

    No adaptation: each output aligns the microphones on its source's direction and
    averages them. Interference is only attenuated by the array's directivity, so it
    is a baseline and a cheap fallback rather than a separator.
    """

    cost = 1.5  # relative CPU per frame, for flowears.stages



    def start(self, ctx: RunContext) -> None:
        self._steer = self.steering(ctx)
        self._nyquist = ctx.meta.frame_length % 2 == 0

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
