"""The parameter groups every tracker shares (:mod:`flowears.groups`).

``track.Kalman`` and ``track.ParticleFilter`` both ``Uses`` each of them, so a graph written for one
loads with the other by changing its ``type:`` line.  :class:`~.tracker.TrackerCore` takes
:class:`Lifecycle`, :class:`Hypotheses`, :class:`Observability`, :class:`Revival` and :class:`Handover`
as they are; :class:`Motion` goes to the per-source filters.

Angles are in degrees and times in seconds, as in graph files: the tracker converts them to radians
and to frames of its update interval, so they mean the same at any hop and sample rate.  Defaults are
the paper's or the reference library's (the probabilities, slots) or, for the parts of the life cycle
that the paper does not have, the values ``docs/blocks/tracking.md`` explains; what suits one scene
(``graphs/manyears.yaml``) is set in the graph, with its reason.
"""

from __future__ import annotations

from flowears.groups import Group
from flowears.params import Param


class Lifecycle(Group):
    """Creation, confirmation and deletion of a track, and the track slots."""

    slots = Param(int, default=8, ge=1, le=32, bind="S",
                  doc="track slots S: most sources tracked at once (the reference library's 8)")
    new_threshold = Param(float, tunable=True, default=0.5, gt=0, lt=1,
                          doc="new-source posterior P_H2(q) that starts a track (the paper's 0.5; the C "
                              "library's cube demo 0.1, robot demo 0.3)")
    new_min_separation = Param(float, tunable=True, default=10.0, ge=0, le=180, unit="deg",
                               doc="no new track this close to an existing one")
    confirm_level = Param(float, tunable=True, default=0.5, gt=0, le=1,
                          doc="P_s at or above which a frame counts as observed for confirmation")
    confirm_time = Param(float, tunable=True, default=0.05, gt=0, unit="s",
                         doc="observed time after which a new track is confirmed and gets an id")
    probation_time = Param(float, tunable=True, default=0.5, gt=0, unit="s",
                           doc="a new track not confirmed within this time is dropped")
    evidence_level = Param(float, tunable=True, default=0.3, gt=0, le=1,
                           doc="a frame is evidence for a track when sum_q P_s(q) P_q reaches this")
    delete_time = Param(float, tunable=True, default=0.5, gt=0, unit="s",
                        doc="a new track is deleted after this long without evidence")
    delete_time_max = Param(float, tunable=True, default=1.5, gt=0, unit="s",
                            doc="the allowance without evidence of a track with establish_time of evidence")
    establish_time = Param(float, tunable=True, default=1.0, gt=0, unit="s",
                           doc="evidence over which the allowance grows from delete_time to delete_time_max")
    moving_speed = Param(float, tunable=True, default=25.0, nullable=True, gt=0, unit="deg/s",
                         doc="the allowance above delete_time shrinks to nothing as a track's speed reaches this; "
                             "null: no shrinking")

    def check(self) -> list[tuple[str, str]]:
        problems = []
        if self.confirm_time > self.probation_time:
            problems.append(("confirm_time", f"must be <= probation_time ({self.probation_time:g} s), or no "
                                             f"new track is confirmed before it is dropped; got "
                                             f"{self.confirm_time:g} s"))
        if self.delete_time_max < self.delete_time:
            problems.append(("delete_time_max", f"must be >= delete_time ({self.delete_time:g} s): the "
                                                f"allowance grows from delete_time to it; got "
                                                f"{self.delete_time_max:g} s"))
        return problems


class Hypotheses(Group):
    """What each potential source may be (false alarm, new source, tracked source; eqs 11-27)."""

    p_false = Param(float, tunable=True, default=0.05, gt=0, lt=1,
                    doc="a priori probability of a false detection (eq 18)")
    p_new = Param(float, tunable=True, default=0.005, gt=0, lt=1, doc="a priori probability of a new source (eq 18)")
    gate = Param(float, default=1e-6, gt=0, lt=1,
                 doc="pairings less likely than this x (false alarm + new source) are pruned")
    assignment = Param(str, default="gated", choices=("gated", "exhaustive"),
                       doc="gated (bounded cost) or exhaustive (all (S+2)^Q, reference and baseline only)")

    def check(self) -> list[tuple[str, str]]:
        if self.p_false + self.p_new >= 1:  # eq 18: what is left is the prior of a tracked source
            return [("p_new", f"plus p_false ({self.p_false:g}) must be below 1, leaving a prior for the "
                              f"tracked sources; got {self.p_new:g}")]
        return []


class Observability(Group):
    """Whether a track is observed: its activity (eqs 20-22) and existence (eq 24), combined by eq 19."""

    p_active_active = Param(float, tunable=True, default=0.7, ge=0, le=1,
                            doc="P(A|A): an active source stays active (eq 20)")
    p_inactive_active = Param(float, tunable=True, default=0.3, ge=0, le=1,
                              doc="P(A|not A): an inactive source becomes active (eq 20)")
    p_b = Param(float, tunable=True, default=0.15, ge=0, le=1, doc="P_b of eq 22 (activity when not observed)")
    p_m = Param(float, tunable=True, default=0.85, ge=0, le=1, doc="P_m of eq 22 (activity gain when observed)")
    p0 = Param(float, tunable=True, default=0.5, gt=0, lt=1,
               doc="P_0: a priori probability a source exists unobserved (eq 24)")

    def check(self) -> list[tuple[str, str]]:
        if self.p_b + self.p_m > 1:  # eq 22: P(A | observed with P_s) = P_b + P_m P_s is a probability
            return [("p_m", f"plus p_b ({self.p_b:g}) must be at most 1: P_b + P_m P_s is the probability a "
                            f"fully observed source is active (eq 22); got {self.p_m:g}")]
        return []


class Revival(Group):
    """A deleted track that comes back, with its id, when its talker is heard again where it may be by now.

    A confirmed track that is deleted keeps its filter, predicted frame by frame without observations, so
    that its uncertainty grows as the motion model says a silent talker may have moved.  A new track
    revives it when the deleted track's predicted density at the new observation is above the uniform
    density of a new talker anywhere on the sphere (``1 / 4 pi`` per steradian): the old talker is then the
    likelier explanation.  A deleted track is forgotten once its density is below that everywhere (its
    talker could be anywhere), after ``revive_time``, or when ``slots`` more recent deleted tracks are kept.
    """

    revive = Param(bool, tunable=True, default=True,
                   doc="deleted tracks come back with their id when heard where they may be by now (their "
                       "predicted density beats a new talker's)")
    revive_time = Param(float, tunable=True, default=30.0, gt=0, unit="s",
                        doc="a deleted track is forgotten after this long at most (bounds memory; a still "
                            "talker's prediction stays narrow for minutes)")


class Merge(Group):
    """Two tracks on one talker become one: the one with more evidence keeps its id."""

    merge = Param(bool, tunable=True, default=True,
                  doc="merge two confirmed tracks whose states (direction and velocity) are statistically "
                      "indistinguishable (a 99 % chi-square test on their difference)")


class Handover(Group):
    """A quiet track deleted at once when a new one is confirmed next to it (its talker moved while silent)."""

    handover_separation = Param(float, tunable=True, default=0.0, ge=0, le=90, unit="deg",
                                doc="a track quiet for delete_time this close to a newly confirmed one is deleted "
                                    "(its talker moved while silent); 0: off")


class Motion(Group):
    """How a source's filter starts and moves: its spread at creation, its velocity model(s)."""

    spawn_spread = Param(float, default=5.0, gt=0, le=60, unit="deg",
                         doc="position standard deviation of a new filter around the observation that made it")
    motion = Param(list[float], default=[0.5, 0.2], names=("alpha", "beta"), ge=0, unit="1/s",
                   doc="damping alpha and excitation beta (> 0) of the velocity model (Table 1's excitation "
                       "state)")
    still_motion = Param(list[float], default=None, names=("alpha", "beta"), ge=0, unit="1/s",
                         doc="damping alpha and excitation beta (> 0) of a second, still velocity model: "
                             "interacting multiple models per track (e.g. [0.5, 0.005]); default: off, one model")
    model_switch_rate = Param(float, default=0.005, gt=0, le=100, unit="1/s",
                              doc="Markov switch rate between the motion and still models (with still_motion); low, "
                                  "or the reverberation's wander of a static talker reads as motion")

    def check(self) -> list[tuple[str, str]]:
        problems = []
        for name in ("motion", "still_motion"):
            value = getattr(self, name)
            if value is not None and value[1] <= 0:  # a zero excitation freezes the velocity's covariance
                problems.append((name, f"item 1 (beta) must be > 0 1/s; got {value[1]} 1/s"))
        return problems


__all__ = ["Lifecycle", "Hypotheses", "Observability", "Revival", "Merge", "Handover", "Motion"]
