"""What every audio source of the library declares once: the parameters of the stream it gives the graph."""

from __future__ import annotations

from flowears.arrays import MicArray
from flowears.blocks.io.nonfinite import nonfinite_param
from flowears.groups import Group
from flowears.params import Param


class InputStream(Group):
    """The stream a source gives the graph: its hop, the array it was recorded with, how much, broken samples."""

    hop = Param(int, default=512, ge=1, le=65536, unit="samples", bind="H", doc="samples per frame")
    array = Param(MicArray, default=None,
                  doc="microphone array of the input (its M checked against the channels); default: none, or a "
                      "sound-card profile's")
    duration = Param(float, default=None, gt=0, nullable=True, unit="s", doc="stop after this much input")
    nonfinite = nonfinite_param()
