"""Small sample-stream blocks: gain and channel selection."""

from __future__ import annotations

import numpy as np

from flowears.block import Block, BlockError, StreamMeta
from flowears.params import Param
from flowears.ports import In, Out, Samples


class Gain(Block):
    """Multiplies every sample by a gain given in decibels."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))
    db = Param(float, default=0.0, ge=-120, le=60, unit="dB", tunable=True, doc="gain")

    def process(self, samples: np.ndarray) -> dict[str, np.ndarray]:
        return {"out": samples * np.float32(10.0 ** (self.db / 20.0))}


class SelectChannels(Block):
    """Keeps some channels, in the order given (0-based indices)."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("C", "H"))
    channels = Param(list[int], length=(1, None), ge=0, doc="0-based channel indices to keep, e.g. [0, 2]")

    def derive(self, meta: StreamMeta) -> StreamMeta:
        if meta.array is not None:
            if max(self.channels) >= meta.array.count:
                raise BlockError(f"channel {max(self.channels)} does not exist: the array has "
                                 f"{meta.array.count} microphones")
            from flowears.arrays import MicArray

            sub = MicArray(f"{meta.array.name}[{self.channels}]", meta.array.positions[self.channels])
            meta = meta.with_(self.type_name, array=sub)
        return meta

    def sizes(self, meta: StreamMeta) -> dict[str, int]:
        return {"C": len(self.channels)}

    def start(self, ctx) -> None:
        if max(self.channels) >= ctx.sizes["M"]:
            raise BlockError(f"channel {max(self.channels)} does not exist: the input has {ctx.sizes['M']}")
        self._idx = np.asarray(self.channels)

    def process(self, samples: np.ndarray) -> dict[str, np.ndarray]:
        return {"out": samples[:, self._idx]}
