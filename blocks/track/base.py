"""The parts of the tracking blocks that do not depend on the per-source filter.

``track.ParticleFilter`` and ``track.Kalman`` share ports and every parameter of the multi-source
logic, so that a graph swaps one for the other by changing its ``type:`` line.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from flowears.block import Block, BlockError, RunContext, StreamMeta
from flowears.params import Param
from flowears.ports import In, Out, Potentials, Tracks

from .tracker import TrackerConfig, TrackerCore


class TrackerBlock(Block):
    """Base of the tracking blocks: potentials ``(T, Q, 5)`` in, tracks ``(T, S, 5)`` out."""

    potentials = In(Potentials("Q"), doc="potential sources: x, y, z (unit), energy, probability (eq 6)")
    tracks = Out(Tracks("S"), doc="tracked sources: id (-1 empty), x, y, z (unit), activity P(A|O)")

    slots = Param(int, default=8, ge=1, le=32, bind="S", doc="track slots S: most sources tracked at once")
    p_false = Param(float, default=0.05, gt=0, lt=1, doc="a priori probability of a false detection (eq 18)")
    p_new = Param(float, default=0.005, gt=0, lt=1, doc="a priori probability of a new source (eq 18)")
    p_active_active = Param(float, default=0.7, ge=0, le=1, doc="P(A|A): an active source stays active (eq 20)")
    p_inactive_active = Param(float, default=0.3, ge=0, le=1,
                              doc="P(A|not A): an inactive source becomes active (eq 20)")
    p_b = Param(float, default=0.15, ge=0, le=1, doc="P_b of eq 22 (activity when not observed)")
    p_m = Param(float, default=0.85, ge=0, le=1, doc="P_m of eq 22 (activity gain when observed)")
    p0 = Param(float, default=0.5, gt=0, lt=1, doc="P_0: a priori probability a source exists unobserved (eq 24)")
    new_threshold = Param(float, default=0.1, gt=0, lt=1,
                          doc="new-source posterior P_H2(q) that starts a track (cube demo 0.1, robot 0.3)")
    new_min_separation = Param(float, default=10.0, ge=0, le=180, unit="deg",
                               doc="no new track this close to an existing one")
    confirm_level = Param(float, default=0.5, gt=0, le=1,
                          doc="P_s at or above which a frame counts as observed for confirmation")
    confirm_time = Param(float, default=0.05, gt=0, unit="s",
                         doc="observed time after which a new track is confirmed and gets an id")
    probation_time = Param(float, default=0.5, gt=0, unit="s",
                           doc="a new track not confirmed within this time is dropped")
    evidence_level = Param(float, default=0.3, gt=0, le=1,
                           doc="a frame is evidence for a track when sum_q P_s(q) P_q reaches this")
    delete_time = Param(float, default=0.5, gt=0, unit="s",
                        doc="a new track is deleted after this long without evidence")
    delete_time_max = Param(float, default=1.5, gt=0, unit="s",
                            doc="the allowance without evidence of a track with establish_time of evidence")
    establish_time = Param(float, default=1.0, gt=0, unit="s",
                           doc="evidence over which the allowance grows from delete_time to delete_time_max")
    moving_speed = Param(float, default=25.0, nullable=True, gt=0, unit="deg/s",
                         doc="the allowance above delete_time shrinks to nothing as a track's speed reaches this; "
                             "null: no shrinking")
    revive_time = Param(float, default=0.0, ge=0, unit="s",
                        doc="a deleted track can come back, with its id, for this long (0: never)")
    revive_separation = Param(float, default=10.0, gt=0, le=90, unit="deg",
                              doc="a new track this close to a deleted one revives it")
    handover_separation = Param(float, default=0.0, ge=0, le=90, unit="deg",
                                doc="a track quiet for delete_time this close to a newly confirmed one is deleted "
                                    "(its talker moved while silent); 0: off")
    gate = Param(float, default=1e-6, gt=0, lt=1,
                 doc="pairings less likely than this x (false alarm + new source) are pruned")
    assignment = Param(str, default="gated", choices=("gated", "exhaustive"),
                       doc="gated (bounded cost) or exhaustive (all (S+2)^Q, reference and baseline only)")
    update_interval = Param(float, default=None, nullable=True, gt=0, unit="s",
                            doc="Delta T between updates; default: hop / sample_rate of the stream")
    seed = Param(int, default=None, nullable=True, ge=0,
                 doc="random seed of this block; default: derived from the graph seed and the block id")

    # ---------------------------------------------------------------------------------------------
    def check_params(self) -> list[tuple[str, str]]:
        problems = super().check_params()
        if self.p_false + self.p_new >= 1:  # eq 18: what is left is the prior of a tracked source
            problems.append(("p_new", f"plus p_false ({self.p_false:g}) must be below 1, leaving a prior for "
                                      f"the tracked sources; got {self.p_new:g}"))
        if self.confirm_time > self.probation_time:
            problems.append(("confirm_time", f"must be <= probation_time ({self.probation_time:g} s), or no "
                                             f"new track is confirmed before it is dropped; got "
                                             f"{self.confirm_time:g} s"))
        if self.delete_time_max < self.delete_time:
            problems.append(("delete_time_max", f"must be >= delete_time ({self.delete_time:g} s): the "
                                                f"allowance grows from delete_time to it; got "
                                                f"{self.delete_time_max:g} s"))
        return problems

    def derive(self, meta: StreamMeta) -> StreamMeta:
        self.interval(meta)
        return meta

    def make_bank(self, dt: float, rng: np.random.Generator) -> Any:
        """The per-source filter bank (implemented by each tracking block)."""
        raise NotImplementedError

    def config(self) -> TrackerConfig:
        """The multi-source parameters as a :class:`~.tracker.TrackerConfig`."""
        return TrackerConfig(
            p_false=self.p_false, p_new=self.p_new, p_active_active=self.p_active_active,
            p_inactive_active=self.p_inactive_active, p_b=self.p_b, p_m=self.p_m, p0=self.p0,
            new_threshold=self.new_threshold, new_min_separation=math.radians(self.new_min_separation),
            confirm_level=self.confirm_level, confirm_time=self.confirm_time,
            probation_time=self.probation_time, evidence_level=self.evidence_level,
            delete_time=self.delete_time, delete_time_max=self.delete_time_max,
            establish_time=self.establish_time,
            moving_speed=math.inf if self.moving_speed is None else math.radians(self.moving_speed),
            gate=self.gate, assignment=self.assignment, revive_time=self.revive_time,
            revive_separation=math.radians(self.revive_separation),
            handover_separation=math.radians(self.handover_separation))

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
        slots = int(ctx.sizes.get("S", self.slots))
        rng = ctx.rng() if self.seed is None else np.random.default_rng(self.seed)
        self._core = TrackerCore(self.make_bank(dt, rng), self.config(), slots, dt)

    def process(self, potentials: np.ndarray) -> dict[str, np.ndarray]:
        return {"tracks": self._core.run(potentials)}
