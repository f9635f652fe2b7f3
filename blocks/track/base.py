"""The parts of the tracking blocks that do not depend on the per-source filter.

``track.ParticleFilter`` and ``track.Kalman`` share ports and the parameter groups of the multi-source
logic (:mod:`.groups`, handed as they are to :class:`~.tracker.TrackerCore`), and each ``Uses`` the
:class:`~.groups.Motion` group too, so that a graph swaps one for the other by changing its ``type:`` line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.groups import Uses
from flowears.params import Param
from flowears.ports import In, Out, Potentials, Tracks

from .groups import Handover, Hypotheses, Lifecycle, Merge, Observability, Revival
from .tracker import TrackerCore


class TrackerBlock(Block):
    """Base of the tracking blocks: potentials ``(T, Q, 5)`` in, tracks ``(T, S, 5)`` out."""

    potentials = In(Potentials("Q"), doc="potential sources: x, y, z (unit), energy, probability (eq 6)")
    tracks = Out(Tracks("S"), doc="tracked sources: id (-1 empty), x, y, z (unit), activity P(A|O)")

    #: whether the filters draw random numbers (``make_bank`` then gets a generator)
    random = True

    lifecycle = Uses(Lifecycle)
    hypotheses = Uses(Hypotheses)
    observability = Uses(Observability)
    revival = Uses(Revival)
    merging = Uses(Merge)
    handover = Uses(Handover)
    update_interval = Param(float, default=None, nullable=True, gt=0, unit="s",
                            doc="Delta T between updates; default: hop / sample_rate of the stream")
    seed = Param(int, default=None, nullable=True, ge=0,
                 doc="random seed of this block; default: derived from the graph seed and the block id")

    # ---------------------------------------------------------------------------------------------
    def derive(self, meta: StreamMeta) -> StreamMeta:
        self.interval(meta)
        return meta

    def make_bank(self, dt: float, rng: np.random.Generator | None) -> Any:
        """The per-source filter bank (implemented by each tracking block); ``rng`` is None unless ``random``."""
        raise NotImplementedError

    def interval(self, meta: StreamMeta) -> float:
        """Seconds between two frames: ``update_interval`` or the stream's hop / sample rate."""
        if self.update_interval is not None:
            return float(self.update_interval)
        rate = meta.frame_rate
        if not rate:
            raise BlockError(f"{self.type_name}: the stream has no sample rate and hop, so the update "
                             "interval is unknown; set update_interval (seconds)")
        return 1.0 / rate

    def start(self, ctx: RunContext) -> None:
        dt = self.interval(ctx.meta)
        rng = None
        if self.random:   # numpy.random is imported only by a tracker that draws (8 ms of a run's start)
            rng = ctx.rng() if self.seed is None else np.random.default_rng(self.seed)
        slots = int(ctx.sizes.get("S", self.lifecycle.slots))
        self._core = TrackerCore(self.make_bank(dt, rng), dt, **self._core_groups(slots))

    def _core_groups(self, slots: int) -> dict[str, Any]:
        """The groups :class:`TrackerCore` takes, the life cycle sized to the stream's ``slots`` (its S)."""
        lifecycle = self.lifecycle
        if slots != lifecycle.slots:
            lifecycle = lifecycle.replace(slots=slots)
        return {"lifecycle": lifecycle, "hypotheses": self.hypotheses, "observability": self.observability,
                "revival": self.revival, "merge": self.merging, "handover": self.handover}

    def process(self, potentials: np.ndarray) -> dict[str, np.ndarray]:
        return {"tracks": self._core.run(potentials)}

    def retuned(self, changed: dict[str, Any]) -> None:
        """Hand the multi-source logic its new groups; the tracks, ids and filters carry on."""
        self._core.retune(**self._core_groups(self._core.slots))
