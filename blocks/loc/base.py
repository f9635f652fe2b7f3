"""What every localizer is: the ports, the array, the parameter groups and the checks they share
(``loc.SrpPhat``, ``loc.Music``), so that a method differs from its siblings only in how it searches."""

from __future__ import annotations

from flowears.arrays import SPEED_OF_SOUND, MicArray
from flowears.block import Block, StreamMeta
from flowears.blocks.geometry import NearField, near_field_problems
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Out, Potentials, Spectra, Weights

from .checks import check_band, check_geometry, check_stream, own_array_size, stream_array
from .groups import Band, Detection, DiffuseField, SearchGrid


class Localizer(Block):
    """Base of the localizers: STFT frames (and SNR weights) in, Q potential sources per frame out.

    Every localizer takes the same groups (what it reports, the band, the grid and its search, the
    propagation model) and is checked the same way against the stream before anything runs: the band
    against the sample rate, the array against the full-sphere search, the modelled distance against
    the array.  A subclass declares its own parameters and implements ``start`` and ``process``.
    """

    spectra = In(Spectra("M", "K"), doc="STFT frames")
    weights = In(Weights("M", "K"), optional=True, doc="SNR weights zeta (noise.SnrWeight); none: plain PHAT")
    potentials = Out(Potentials("Q"), doc="x, y, z (unit vector), energy, probability")

    array = Param(MicArray, default=None, doc="microphone geometry; default: the array carried by the stream")
    detection = Uses(Detection)
    band = Uses(Band)
    grid = Uses(SearchGrid)
    near_field = Uses(NearField)
    diffuse_field = Uses(DiffuseField)
    speed_of_sound = Param(float, default=SPEED_OF_SOUND, gt=0, unit="m/s", doc="speed of sound")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        check_stream(self, meta)
        arr = stream_array(self, meta)
        check_geometry(self, arr, meta)
        check_band(self, meta)
        near_field_problems(self.near_field, arr)
        return meta

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return own_array_size(self)
