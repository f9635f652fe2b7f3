"""What every separator is: the ports, the array and the steering model they share (``sep.Gss``, ``sep.Mvdr``,
``sep.DelayAndSum``), so that a method differs from its siblings only in how it separates."""

from __future__ import annotations

from flowears.arrays import SPEED_OF_SOUND, MicArray
from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.blocks.geometry import NearField, near_field_problems
from flowears.blocks.sep.steering import Steering, array_from, check_stream
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Out, SourceSpectra, Spectra, Tracks


class Separator(Block):
    """Base of the separators: microphone spectra and tracks in, one spectrum per track slot out.

    A subclass declares its own parameters and implements ``start`` (calling :meth:`steering` for the
    steering vectors of its array) and ``process``.
    """

    spectra = In(Spectra("M", "K"), doc="microphone spectra (from dsp.Stft)")
    tracks = In(Tracks("S"), doc="tracked sources: the directions to separate")
    separated = Out(SourceSpectra("S", "K"), doc="separated source spectra, slot order of the tracks")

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

    def steering(self, ctx: RunContext) -> Steering:
        """The steering vectors of the run's array (checked against the spectra's M and K)."""
        meta = ctx.meta
        arr = array_from(self.array, meta, self.type_name)
        m, k = ctx.sizes["M"], ctx.sizes["K"]
        if arr.count != m:
            raise BlockError(f"{self.type_name}: the array {arr.name} has {arr.count} microphones but the "
                             f"spectra have M={m}")
        steering = Steering(arr.positions, meta.sample_rate, meta.frame_length, self.speed_of_sound,
                            self.near_field)
        if steering.k != k:
            raise BlockError(f"{self.type_name}: K={k} does not match the frame length {meta.frame_length}")
        return steering
