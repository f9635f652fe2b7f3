"""Multi-source tracking shared by the particle-filter and Kalman trackers.

:class:`TrackerCore` holds what does not depend on how one source is filtered: the observation
probabilities of each track (activity, eqs 20-22, and existence, eq 24, combined by eq 19), the
assignment posteriors (eqs 14-27, :mod:`.assignment`), source creation, confirmation and deletion,
ids and track slots.  The per-source filters are a *bank* (:class:`FilterBank`): the particle
filters of :mod:`.particle_filter` or the Kalman filters of :mod:`.kalman`.

Life of a track: an observation whose new-source posterior ``P_H2(q)`` exceeds ``new_threshold``
starts a *tentative* track in a free slot; it is *confirmed* (gets the next id, and appears on the
output) once it has been observed (``P_s >= confirm_level``) in frames totalling ``confirm_time``,
or dropped if that does not happen within ``probation_time``.  A frame is *evidence* for a track when
``sum_q P_s(q) P_q >= evidence_level``: the track took a potential, weighted by how likely that
potential is a real source (eq 6), so that the low fixed probabilities of the later potentials of a
frame, which fall on reflections and side lobes, do not keep a track alive on their own.  A confirmed
track is deleted after ``delete_time`` seconds without evidence; the allowance grows to
``delete_time_max`` as the track gathers ``establish_time`` seconds of evidence, so that a talker's
track outlives the pauses between sentences while a short-lived track on a reflection goes quickly.
Ids start at 1 and are never reused within a run; a track keeps its slot for its whole life.

Revival (``revive``): a confirmed track that is deleted is kept aside with its filter as it was when its
evidence last stopped (while quiet, a track follows weak potentials, reflections and noise, away from where
its talker was), which goes on predicting without observations from then, so that its uncertainty grows the
way the motion model says a silent talker may move.  A new observation revives it when the deleted track's
predicted density there (with a first observation's scatter, ``spawn_spread``) is above the uniform density
``1 / 4 pi`` of a new talker anywhere: the new track starts from the old filter, and once observed for a
quarter of ``confirm_time`` takes back its id and its evidence (a revival not confirmed puts the deleted track
back).  A talker who pauses keeps one id for as long as it can plausibly be where its track predicts; the
deleted track does not appear on the output while it is away, and is forgotten when its density is below the
uniform one everywhere, after ``revive_time``, or when more recently deleted tracks fill the slot count.

Merge (``merge``): two confirmed tracks whose states (direction and velocity) differ by less than their
uncertainty allows (a 99 % chi-square test on the 6-D difference with the sum of their covariances) are
one talker tracked twice; the one with less evidence is deleted and the other keeps its id.  Two
talkers crossing are not merged: their velocities differ.

Hand-over (``handover_separation`` > 0): when a track is confirmed within that angle of a confirmed track
that has had no evidence for ``delete_time`` or more, the quiet one is deleted at once rather than at the
end of its allowance: its talker has most likely walked there while silent (a still track cannot follow
a silent walker, and would stay where it was, false, for up to ``delete_time_max``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .assignment import exhaustive_posteriors, pair_and_new_posteriors
from .groups import Handover, Hypotheses, Lifecycle, Merge, Observability, Revival

LOG_4PI = math.log(4.0 * math.pi)
#: 99 % quantile of the chi-square law with 6 degrees of freedom: the merge test of two 6-D states.
CHI2_6_99 = 16.812
#: Tracks farther apart than this are never tested for a merge (a cheap pre-filter).
MERGE_COS = math.cos(math.radians(30.0))
_MERGE_RIDGE = 1e-9 * np.eye(6)   # keeps the sum of two covariances invertible (a radial direction is flat)


class FilterBank(Protocol):
    """One filter per track, stored compactly (``n`` tracks, in the order they were spawned)."""

    n: int

    def predict(self) -> None:
        """Advance every filter by one update interval."""

    def log_likelihood(self, obs: np.ndarray) -> np.ndarray:
        """``(n, Q)`` log ``p(O_q | track)`` (eq 17) for unit vectors ``obs`` ``(Q, 3)``."""

    def update(self, obs: np.ndarray, p_pair: np.ndarray, p_seen: np.ndarray) -> None:
        """Correct each filter with ``p_pair`` ``(n, Q)`` = ``P_s(q)`` and ``p_seen`` ``(n,)`` = ``P_s``."""

    def positions(self) -> np.ndarray:
        """``(n, 3)`` unit vectors, the current estimate of each track."""

    def speeds(self) -> np.ndarray:
        """``(n,)`` angular speed of each track's estimate, rad/s."""

    def spawn(self, direction: np.ndarray) -> None:
        """Append a filter started at unit vector ``direction`` ``(3,)``."""

    def remove(self, keep: np.ndarray) -> None:
        """Keep only the filters where ``keep`` ``(n,)`` is true."""

    # Optional, for revival (a bank without them never revives a track):
    #   snapshot(k) -> object: a copy of filter k's state;
    #   advance(snapshot, frames: int) -> object: that state predicted over ``frames`` frames;
    #   log_density(snapshot, obs (Q, 3)) -> ((Q,), float): log density per steradian of an observation of
    #       the snapshot's source at ``obs``, and its peak;
    #   restore(snapshot, frames: int) -> None: append that filter, predicted over ``frames`` frames.
    # Optional, for merging: states() -> ((n, 6), (n, 6, 6)): direction and velocity and their covariance.


@dataclass
class Ghost:
    """A confirmed track that was deleted, kept for revival.

    Attributes
    ----------
    id : int
        Its id.
    evident : int
        Frames of evidence it had gathered.
    frame : int
        Frame count at its deletion.
    filter : object
        Its filter's :meth:`FilterBank.snapshot`, predicted up to frame ``at``.
    at : int
        Frame count the filter is predicted to.
    """

    id: int
    evident: int
    frame: int
    filter: object
    at: int


def frames_for(seconds: float, dt: float) -> int:
    """Number of frames (at least 1) covering ``seconds`` at update interval ``dt``."""
    return max(1, int(math.ceil(seconds / dt - 1e-9)))


class TrackerCore:
    """Tracks potential sources frame by frame with a bank of per-source filters.

    The per-track quantities are Python lists of floats and ints: with at most a few tracks and
    potentials a frame, plain float arithmetic costs less than the numpy calls it replaces, and gives
    the same numbers (the same IEEE operations in the same order).  Logarithms, exponentials, sums and
    products of arrays stay numpy calls, whose rounding the filters' results depend on.

    Parameters
    ----------
    bank : FilterBank
        The per-source filters (empty at start).
    dt : float
        Update interval (seconds between frames); the groups' times are converted to frames of it.
    lifecycle : Lifecycle
        Track slots S (the most tracks, tentative or confirmed, alive at once), creation,
        confirmation and deletion.
    hypotheses : Hypotheses
        Priors of a false alarm and a new source (eq 18), gating and the assignment method.
    observability : Observability
        Activity and existence probabilities (eqs 19-24).
    revival : Revival
        Whether a deleted track can come back with its id, and for how long at most.
    merge : Merge
        Whether two tracks on one talker are merged.
    handover : Handover
        The hand-over angle (0: off).
    """

    def __init__(self, bank: FilterBank, dt: float, *, lifecycle: Lifecycle = Lifecycle(),
                 hypotheses: Hypotheses = Hypotheses(), observability: Observability = Observability(),
                 revival: Revival = Revival(), merge: Merge = Merge(), handover: Handover = Handover()) -> None:
        self.bank = bank
        self.slots = int(lifecycle.slots)
        self.dt = float(dt)
        self.frame = 0                   # frames processed
        self.ghosts: list[Ghost] = []    # deleted confirmed tracks, oldest first
        self.retune(lifecycle=lifecycle, hypotheses=hypotheses, observability=observability, revival=revival,
                    merge=merge, handover=handover)
        self._blank = np.zeros((self.slots, 5))
        self._blank[:, 0] = -1.0
        self.next_id = 1
        self.slot: list[int] = []        # slot of each track
        self.ids: list[int] = []         # -1 while tentative
        self.p_exist: list[float] = []   # P(E_s^l | O^{1:l-1}), eq 24
        self.p_seen: list[float] = []    # P_s^l, eq 23
        self.a_post: list[float] = []    # P(A_s^l | O^{1:l}), eq 21
        self.age: list[int] = []         # frames since spawned
        self.seen: list[int] = []        # frames with P_s >= confirm_level
        self.evident: list[int] = []     # frames of evidence (sum_q P_s(q) P_q >= evidence_level)
        self.quiet: list[int] = []       # consecutive frames without evidence
        self.revive: list[Ghost | None] = []   # the deleted track a tentative one would revive
        # each track's filter as it was when its evidence last stopped (frame, snapshot), for revival: what it
        # becomes while quiet follows weak potentials (reflections, noise) and is not where its talker was
        self.anchor: list[tuple[int, object] | None] = []
        # diagnostics of the last frame
        self.last_p_pair = np.zeros((0, 0))
        self.last_p_h2 = np.zeros(0)

    def retune(self, *, lifecycle: Lifecycle | None = None, hypotheses: Hypotheses | None = None,
               observability: Observability | None = None, revival: Revival | None = None,
               merge: Merge | None = None, handover: Handover | None = None) -> None:
        """Take new parameter groups (those given), between two frames; the tracks and their filters stay.

        Times are converted to frames of the update interval again; the slot count cannot change.
        """
        if lifecycle is not None and getattr(self, "lifecycle", None) is not None and lifecycle.slots != self.slots:
            raise ValueError(f"slots cannot change while tracking ({self.slots} -> {lifecycle.slots})")
        given = {"lifecycle": lifecycle, "hypotheses": hypotheses, "observability": observability,
                 "revival": revival, "merge": merge, "handover": handover}
        for name, group in given.items():
            if group is not None:
                setattr(self, name, group)
        lifecycle, hypotheses, observability = self.lifecycle, self.hypotheses, self.observability
        revival, merge, handover, bank, dt = self.revival, self.merge, self.handover, self.bank, self.dt
        self.confirm_frames = frames_for(lifecycle.confirm_time, dt)
        # a revived track is confirmed in a quarter of the time a new one takes: the revival test already found a
        # known talker likelier than a new one there
        self.revive_confirm_frames = frames_for(lifecycle.confirm_time / 4, dt)
        self.probation_frames = frames_for(lifecycle.probation_time, dt)
        self.delete_frames = frames_for(lifecycle.delete_time, dt)
        self.delete_frames_max = max(self.delete_frames, frames_for(lifecycle.delete_time_max, dt))
        self.establish_frames = frames_for(lifecycle.establish_time, dt)
        revivable = all(callable(getattr(bank, name, None)) for name in ("snapshot", "advance", "log_density",
                                                                             "restore"))
        self.revive_frames = frames_for(revival.revive_time, dt) if revival.revive and revivable else 0
        if not self.revive_frames:
            self.ghosts = []
        self._merging = merge.merge and callable(getattr(bank, "states", None))
        hand = math.radians(handover.handover_separation)
        self._cos_handover = math.cos(hand) if hand > 0 else None
        # the values read every frame, as plain floats (a group's attribute is a dictionary look-up)
        self._p0, self._p_aa, self._p_ia = observability.p0, observability.p_active_active, \
            observability.p_inactive_active
        self._p_b, self._p_m = observability.p_b, observability.p_m
        self._new_threshold = lifecycle.new_threshold
        self._confirm_level, self._evidence_level = lifecycle.confirm_level, lifecycle.evidence_level
        self._moving_speed = math.inf if lifecycle.moving_speed is None else math.radians(lifecycle.moving_speed)
        self._log_false = math.log(hypotheses.p_false) - LOG_4PI
        self._log_new = math.log(hypotheses.p_new) - LOG_4PI
        self._cos_sep = math.cos(math.radians(lifecycle.new_min_separation))
        if hypotheses.assignment == "exhaustive":
            self._posteriors = lambda h0, h2, pair: exhaustive_posteriors(h0, h2, pair)[::2]
        else:
            gate = hypotheses.gate
            self._posteriors = lambda h0, h2, pair: pair_and_new_posteriors(h0, h2, pair, gate=gate)

    # ----------------------------------------------------------------------------------------------
    def run(self, frames: np.ndarray) -> np.ndarray:
        """Process ``T`` frames of potentials ``(T, Q, 5)`` and return the tracks ``(T, S, 5)``."""
        frames = np.asarray(frames, np.float64)
        out = np.empty((frames.shape[0], self.slots, 5))
        out[:] = self._blank
        if frames.shape[0]:
            xyz = frames[..., :3]
            norms = np.sqrt(np.einsum("tqk,tqk->tq", xyz, xyz)).tolist()
            for row, norm, dest in zip(frames.tolist(), norms, out):
                self._step(row, norm, dest)
        return out

    def step(self, frame: np.ndarray) -> np.ndarray:
        """Process one frame of potentials ``(Q, 5)`` and return the tracks ``(S, 5)``."""
        return self.run(np.asarray(frame, np.float64)[None])[0]

    def _step(self, frame: list[list[float]], norms: list[float], out: np.ndarray) -> None:
        """One frame: potentials as rows of 5 floats, their direction norms; writes the tracks to ``out``."""
        self.frame += 1
        if self.ghosts and self.frame - self.ghosts[0].frame > self.revive_frames:
            self.ghosts = [g for g in self.ghosts if self.frame - g.frame <= self.revive_frames]
        # the usable potentials: rows with a non-finite value or a (near) zero direction are skipped (localizers
        # may pad with them); probabilities are clipped to [1e-12, 1 - 1e-12] so that every logarithm stays finite
        obs_rows, probs = [], []
        for (x, y, z, _, p), norm in zip(frame, norms):
            if norm > 0.5 and math.isfinite(p):          # False for NaN too
                obs_rows.append((x / norm, y / norm, z / norm))
                probs.append(min(max(p, 1e-12), 1.0 - 1e-12))
        nq, n = len(probs), len(self.ids)
        if not n and not nq:
            self.last_p_pair, self.last_p_h2 = _NO_PAIR, _NO_PROB
            return
        if n:
            p0, pia = self._p0, self._p_ia
            gain = self._p_aa - pia
            a_prior = [pia + gain * a for a in self.a_post]                                       # eq 20
            e_prior = [s + (1.0 - s) * p0 * e / (1.0 - (1.0 - p0) * e)
                       for s, e in zip(self.p_seen, self.p_exist)]                                # eq 24
            p_obs = [max(e * a, 1e-300) for e, a in zip(e_prior, a_prior)] if nq else []          # eq 19
        if nq:
            obs = np.array(obs_rows)
            # one array for the logarithms: P_q, P(Obs_s), then -P_q for log1p
            values = np.array(probs + p_obs + [-p for p in probs]) if n else np.array(probs + [-p for p in probs])
            m = values.size - nq
            prob = values[:nq]
            logs = np.log(values[:m])
            log_p = logs[:nq]
            log_h0 = np.log1p(values[m:])
            log_h0 += self._log_false                                      # eqs 17-18, H0
            log_h2 = log_p + self._log_new                                 # eqs 17-18, H2
        else:
            obs = _NO_OBS
        if n:
            self.bank.predict()
            if nq:
                log_obs = logs[nq:]
                log_pair = self.bank.log_likelihood(obs).T                 # eq 17, H1
                log_pair += log_p[:, None]
                log_pair += log_obs[None, :]                               # eq 18, H1
                p_pair, p_h2 = self._posteriors(log_h0, log_h2, log_pair)
                p_seen_arr = np.minimum(np.add.reduce(p_pair, axis=0), 1.0)  # eq 23
                evidence = (prob @ p_pair).tolist()
            else:
                p_pair, p_h2 = np.zeros((0, n)), _NO_PROB
                p_seen_arr = np.zeros(n)
                evidence = [0.0] * n
            self.last_p_pair, self.last_p_h2 = p_pair, p_h2
            if self.revive_frames:
                self._anchor(evidence)
            self.bank.update(obs, p_pair.T, p_seen_arr)
            p_seen = p_seen_arr.tolist()
            pb, pm = self._p_b, self._p_m
            a_post = []
            for a, s in zip(a_prior, p_seen):
                a_obs = pb + pm * s                                                               # eq 22
                on = a * a_obs
                a_post.append(on / (on + (1.0 - a) * (1.0 - a_obs) + 1e-300))                    # eq 21
            self.a_post, self.p_exist, self.p_seen = a_post, e_prior, p_seen
            self._lifecycle(evidence)
        else:
            p_h2 = np.exp(log_h2 - np.logaddexp(log_h0, log_h2))
            self.last_p_pair, self.last_p_h2 = np.zeros((nq, 0)), p_h2
        if nq and np.maximum.reduce(p_h2) > self._new_threshold:
            self._create(obs, p_h2)
        if self.ids:
            self._output(out)

    # ----------------------------------------------------------------------------------------------
    def _lifecycle(self, evidence: list[float]) -> None:
        level, confirm = self._confirm_level, self._evidence_level
        self.age = age = [a + 1 for a in self.age]
        self.seen = seen = [c + (s >= level) for c, s in zip(self.seen, self.p_seen)]
        got = [e >= confirm for e in evidence]
        self.evident = evident = [c + g for c, g in zip(self.evident, got)]
        self.quiet = quiet = [0 if g else c + 1 for c, g in zip(self.quiet, got)]
        # the allowance without evidence grows from delete_time to delete_time_max with the evidence gathered,
        # and back down as the track's speed approaches moving_speed; the speeds are only computed when a
        # deletion depends on them (between the shortest and the longest allowance)
        low, span, establish = self.delete_frames, self.delete_frames_max - self.delete_frames, self.establish_frames
        top = self._moving_speed
        limited = math.isfinite(top)
        ids, drop, speeds = self.ids, [], None
        confirmed = []
        for k in range(len(ids)):
            if ids[k] < 0:
                # a revival is confirmed in a quarter of confirm_time (the revival test found a known talker
                # likelier than a new one there). On the dev suite's 3-D arrays, at once against after
                # confirm_time: IDF1 0.643 -> 0.662, detection 0.78 -> 0.82. Later, on all its scenes, after a
                # frame, 1/4, 1/2, 3/4 and all of confirm_time: IDF1 0.43 for all (3-D arrays 0.69 up to 1/2,
                # then 0.68), ghost time 3.91, 3.83, 3.70, 3.55, 3.40 s a scene, detection 0.50, 0.50, 0.49,
                # 0.49, 0.48: the longest wait that costs no detection (1/2 also took the moving_b scene of
                # tests/graphs from 0.96 to 0.949)
                revived = self.revive[k] is not None and seen[k] >= self.revive_confirm_frames
                if seen[k] >= self.confirm_frames or revived:
                    confirmed.append(k)
                    ghost = self.revive[k]
                    if ghost is None:
                        ids[k] = self.next_id
                        self.next_id += 1
                    else:                         # the deleted track is back: its id and its evidence
                        ids[k] = ghost.id
                        evident[k] += ghost.evident
                        self.revive[k] = None
                else:
                    drop.append(age[k] >= self.probation_frames)
                    continue
            q = quiet[k]
            if q < low:
                drop.append(False)
                continue
            extra = span * min(evident[k] / establish, 1.0)
            if limited and extra and q < low + int(extra):
                if speeds is None:
                    speeds = self.bank.speeds().tolist()
                extra *= min(max(1.0 - speeds[k] / top, 0.0), 1.0)
                if extra != extra:                # NaN speed
                    drop.append(True)
                    continue
            drop.append(q >= low + int(extra))
        if confirmed and self._cos_handover is not None:
            self._hand_over(confirmed, drop)
        merged = self._merged(drop) if self._merging else ()
        if any(drop):
            self._keep([not d for d in drop], merged)

    def _anchor(self, evidence: list[float]) -> None:
        """Keep the predicted filter of each confirmed track whose evidence stops this frame (before the frame's
        update): the state a deleted track is remembered by."""
        level = self._evidence_level
        for k, (e, q) in enumerate(zip(evidence, self.quiet)):
            if e < level and q == 0 and self.ids[k] >= 0:
                self.anchor[k] = (self.frame, self.bank.snapshot(k))

    def _merged(self, drop: list[bool]) -> set[int]:
        """Mark for deletion the confirmed tracks that duplicate another; their indices.

        Of two confirmed tracks whose 6-D states differ by less than the 99 % chi-square bound under the sum
        of their covariances, the one with less evidence goes (the other keeps its id).
        """
        live = [k for k, i in enumerate(self.ids) if i >= 0 and not drop[k]]
        if len(live) < 2:
            return set()
        positions = self.bank.positions()
        close = [(a, b) for n, a in enumerate(live) for b in live[n + 1:]
                 if float(positions[a] @ positions[b]) > MERGE_COS]
        if not close:
            return set()
        x, cov = self.bank.states()
        merged: set[int] = set()
        for a, b in close:
            if a in merged or b in merged:
                continue
            d = x[a] - x[b]
            c = cov[a] + cov[b] + _MERGE_RIDGE
            if float(d @ np.linalg.solve(c, d)) < CHI2_6_99:
                gone = b if self.evident[a] >= self.evident[b] else a
                merged.add(gone)
                drop[gone] = True
        return merged

    def _hand_over(self, confirmed: list[int], drop: list[bool]) -> None:
        """Mark for deletion the quiet confirmed tracks near the tracks ``confirmed`` in this frame.

        A track without evidence for ``delete_time`` or more, within ``handover_separation`` of a new track:
        its talker is more likely the one now heard there, having moved while silent, than a silent
        neighbour (with revival it comes back if it speaks again where it was).
        """
        positions = self.bank.positions()
        for k in confirmed:
            for j, i in enumerate(self.ids):
                if (j != k and i >= 0 and j not in confirmed and not drop[j] and self.quiet[j] >= self.delete_frames
                        and float(positions[j] @ positions[k]) > self._cos_handover):
                    drop[j] = True

    def _keep(self, keep: list[bool], merged: set[int] | tuple = ()) -> None:
        if self.revive_frames:
            for k, kept in enumerate(keep):
                if kept or k in merged:        # a merged duplicate is not a talker that went quiet
                    continue
                if self.ids[k] >= 0:
                    # remembered as it was when its talker went quiet, predicted from then on (not where the
                    # quiet frames' weak potentials took it)
                    at, state = self.anchor[k] or (self.frame, self.bank.snapshot(k))
                    self.ghosts.append(Ghost(self.ids[k], self.evident[k], self.frame, state, at))
                elif self.revive[k] is not None:
                    # a revival that was not confirmed: the deleted track goes back to wait for its talker (a
                    # stray potential near it must not make it forget the talker)
                    self.ghosts.append(self.revive[k])
            self.ghosts.sort(key=lambda g: g.frame)
            # as many deleted talkers remembered as there are slots to track them: each costs a prediction a
            # frame while new tracks are sought, so a long run in a noisy room must not pile them up
            del self.ghosts[:-self.slots]
        self.bank.remove(np.array(keep, bool))
        for name in ("slot", "ids", "p_exist", "p_seen", "a_post", "age", "seen", "evident", "quiet", "revive",
                     "anchor"):
            setattr(self, name, [v for v, k in zip(getattr(self, name), keep) if k])

    def _create(self, obs: np.ndarray, p_h2: np.ndarray) -> None:
        candidates = np.flatnonzero(p_h2 > self._new_threshold)
        if not candidates.size or self.bank.n >= self.slots:
            return
        existing = self.bank.positions() if self.bank.n else np.zeros((0, 3))
        for q in candidates[np.argsort(-p_h2[candidates], kind="stable")]:
            if self.bank.n >= self.slots:
                break
            if existing.shape[0] and np.max(existing @ obs[q]) > self._cos_sep:
                continue
            free = min(set(range(self.slots)).difference(self.slot))
            ghost = self._ghost_for(obs[q])
            if ghost is None:
                self.bank.spawn(obs[q])
            else:
                self.ghosts.remove(ghost)
                self.bank.restore(ghost.filter, 0)
            self.revive.append(ghost)
            self.anchor.append(None)
            p = float(p_h2[q])
            self.slot.append(free)
            self.ids.append(-1)
            self.p_exist.append(p)
            self.p_seen.append(p)
            self.a_post.append(1.0)
            self.age.append(0)
            self.seen.append(1)       # the observation that created it
            self.evident.append(1)
            self.quiet.append(0)
            existing = np.concatenate([existing, obs[q][None, :]])

    def _ghost_for(self, direction: np.ndarray) -> Ghost | None:
        """The deleted track likeliest to be the talker heard at ``direction`` ``(3,)``, if any beats a new one.

        Each deleted track's filter is predicted up to this frame; one whose predicted density at
        ``direction`` is above the uniform ``1 / 4 pi`` of a new talker is a candidate, the densest wins.  A
        deleted track whose density is below the uniform one everywhere is forgotten.
        """
        if not self.ghosts:
            return None
        best, best_log, kept = None, -LOG_4PI, []
        obs = direction[None, :]
        for g in self.ghosts:
            if g.at < self.frame:
                g.filter, g.at = self.bank.advance(g.filter, self.frame - g.at), self.frame
            at_obs, peak = self.bank.log_density(g.filter, obs)
            if peak <= -LOG_4PI:
                continue
            kept.append(g)
            if float(at_obs[0]) > best_log:
                best, best_log = g, float(at_obs[0])
        self.ghosts = kept
        return best

    def _output(self, out: np.ndarray) -> None:
        """Write the confirmed tracks to their slots of ``out`` ``(S, 5)`` (empty slots already set)."""
        positions = None
        for k, i in enumerate(self.ids):
            if i >= 0:
                if positions is None:
                    positions = self.bank.positions().tolist()
                x, y, z = positions[k]
                out[self.slot[k]] = (i, x, y, z, self.a_post[k])


_NO_OBS = np.zeros((0, 3))
_NO_PROB = np.zeros(0)
_NO_PAIR = np.zeros((0, 0))
_NO_OBS.flags.writeable = _NO_PROB.flags.writeable = _NO_PAIR.flags.writeable = False

