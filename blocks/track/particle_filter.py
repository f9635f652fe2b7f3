"""Particle-filter tracking of sound sources on the unit sphere (paper section 2.3, eqs 7-34).

:class:`ParticleBank` holds one filter of ``F`` particles per tracked source, vectorised over tracks
and particles; :func:`make_particle_tracker` combines it with :class:`~.tracker.TrackerCore`
(assignment, activity, creation and deletion) into a plain tracker testable without a scheduler,
and :class:`ParticleFilter` is the block (``track.ParticleFilter``).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from flowears.groups import Group, Uses
from flowears.params import Param

from .base import TrackerBlock
from .groups import Handover, Hypotheses, Lifecycle, Merge, Motion, Observability, Revival
from .tracker import TrackerCore

STATIONARY, CONSTANT_VELOCITY, EXCITATION = 0, 1, 2


def likelihood_kernel(d: np.ndarray, tail: float = 0.0) -> np.ndarray:
    """``p(O_q | x)`` of eq 31 as a function of the chord distance ``d`` (eq 32).

    ``0.8 exp(-80 d) + 0.18 exp(-8 d) + tail exp(-0.4 d)``; the paper's ``tail`` is 0.02 (see the
    tracking documentation for why the default drops it).
    """
    p = np.multiply(d, -80.0)
    np.exp(p, out=p)
    p *= 0.8
    term = np.multiply(d, -8.0)
    np.exp(term, out=term)
    term *= 0.18
    p += term
    if tail:
        np.multiply(d, -0.4, out=term)
        np.exp(term, out=term)
        term *= tail
        p += term
    return p


try:  # the C function behind np.einsum: the same results without the Python wrapper
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover
    _einsum = np.einsum


def _normalise(pos: np.ndarray, vel: np.ndarray, scratch: np.ndarray | None = None) -> None:
    """Put positions ``(3, ...)`` on the unit sphere and make velocities tangent to it (in place).

    ``scratch``: an optional array of the shape of ``pos`` to work in.
    """
    pos /= np.sqrt(_einsum("k...,k...->...", pos, pos))
    vel -= np.multiply(_einsum("k...,k...->...", vel, pos), pos, out=scratch)


NOISE_POOL = 1 << 18


def _basis_at(u: np.ndarray) -> np.ndarray:
    """``(2, 3)`` orthonormal basis of the plane tangent to the unit sphere at ``u`` ``(3,)``."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, u)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(u, e1)])
_add, _max = np.add.reduce, np.maximum.reduce      # ndarray.sum and .max without their Python wrappers


class ParticleBank:
    """The particle filters of all tracked sources, ``n`` tracks by ``F`` particles.

    Particles are stored component-major, ``(9, n, F)``: position x, y, z, velocity x, y, z, then
    the damping ``a`` and excitation ``b`` of each particle's motion state (eqs 9-10) and the state
    itself, so that every step is a few whole-array numpy operations and resampling one gather.

    Parameters
    ----------
    particles : int
        ``F``, particles per filter.
    dt : float
        ``Delta T`` of eqs 7 and 9, seconds between updates.
    alpha, beta : sequence of 3 float
        Damping (1/s) and excitation (velocity standard deviation, 1/s on the unit sphere) of the
        stationary, constant-velocity and excitation states (Table 1).
    ratios : sequence of 3 float
        Share of particles in each state (Table 1); normalised to sum to 1.
    switch_rate : float
        Rate (1/s) at which a particle draws its state anew from ``ratios``.
    spawn_spread : float
        Standard deviation (unit-sphere units, about radians) of a new filter's particles around
        the observation that created it.
    resample_threshold : float
        Resample when the effective particle count falls below this fraction of ``F`` (eq 34).
    tail : float
        Weight of the broad term of eq 31.
    rng : numpy.random.Generator
        Source of every random number.

    Notes
    -----
    The normal deviates ``F_x`` of eq 8 are read at a random offset from a pool of ``2^18``
    deviates drawn from ``rng`` when the bank is made: drawing 3 n F fresh deviates each frame cost
    more than the rest of the prediction (about 45 us for two tracks).  Consecutive frames read
    different, randomly placed windows, so a particle's excitations are independent over time.
    """

    def __init__(self, particles: int, dt: float, alpha=(2.0, 0.05, 0.5), beta=(0.04, 0.5, 0.2),
                 ratios=(0.1, 0.4, 0.5), switch_rate: float = 2.8, spawn_spread: float = 0.09,
                 resample_threshold: float = 0.7, tail: float = 0.0,
                 rng: np.random.Generator | None = None) -> None:
        self.F = int(particles)
        self.dt = float(dt)
        alpha = np.asarray(alpha, float)
        beta = np.asarray(beta, float)
        a = np.exp(-alpha * dt)                                       # eq 9
        b = beta * np.sqrt(1.0 - a ** 2)                              # eq 10
        self.motion = np.stack([a, b, np.arange(3.0)])               # (3 rows: a, b, state; 3 states)
        self.beta = beta
        r = np.asarray(ratios, float)
        self.cum_ratios = np.cumsum(r / r.sum())
        self.cum_ratios[-1] = 1.0
        self.p_switch = 1.0 - math.exp(-switch_rate * dt)
        self.spawn_spread = float(spawn_spread)
        self.n_min = resample_threshold * self.F
        self.tail = float(tail)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._pool = self.rng.standard_normal(NOISE_POOL)
        self._steps = np.arange(self.F)
        self.X = np.zeros((9, 0, self.F))
        self.w = np.zeros((0, self.F))
        self._est = np.zeros((0, 3))
        self._p = None          # (Q, n, F) kernel values of the last log_likelihood call

    @property
    def n(self) -> int:
        return self.w.shape[0]

    @property
    def pos(self) -> np.ndarray:
        """``(n, F, 3)`` particle positions (a copy)."""
        return np.moveaxis(self.X[0:3], 0, -1).copy()

    @property
    def state(self) -> np.ndarray:
        """``(n, F)`` motion state of each particle (0 stationary, 1 constant velocity, 2 excitation)."""
        return self.X[8].astype(np.intp)

    # ------------------------------------------------------------------------------------------------
    def _normals(self, count: int) -> np.ndarray:
        if count > NOISE_POOL // 4:
            return self.rng.standard_normal(count)
        start = int(self.rng.integers(0, NOISE_POOL - count + 1))
        return self._pool[start:start + count]

    def predict(self) -> None:
        """Eqs 7-10 for every particle, then unit-sphere normalisation."""
        n, F = self.w.shape
        total = n * F
        k = int(self.rng.binomial(total, self.p_switch))
        if k:
            which = self.rng.integers(0, total, k)
            new = self.cum_ratios.searchsorted(self.rng.random(k), side="right")
            states = self.X[6:9].reshape(3, total)
            assert np.shares_memory(states, self.X), "particle states must be contiguous"
            states[:, which] = self.motion[:, new]
        pos, vel = self.X[0:3], self.X[3:6]
        vel *= self.X[6]
        step = np.multiply(self.X[7], self._normals(3 * total).reshape(3, n, F))
        vel += step                                                       # eq 8
        pos += np.multiply(vel, self.dt, out=step)                        # eq 7
        _normalise(pos, vel, step)
        self._p = None

    def log_likelihood(self, obs: np.ndarray) -> np.ndarray:
        """Eq 17: ``log sum_f w_f p(O_q | x_f)``, ``(n, Q)``."""
        n, F = self.w.shape
        t = obs @ self.X[0:3].reshape(3, n * F)
        np.subtract(1.0, t, out=t)
        np.maximum(t, 0.0, out=t)
        t *= 2.0
        d = np.sqrt(t, out=t).reshape(obs.shape[0], n, F)                # eq 32 for unit vectors
        self._p = likelihood_kernel(d, self.tail)                         # eq 31
        return np.log(_einsum("qnf,nf->nq", self._p, self.w))

    def update(self, obs: np.ndarray, p_pair: np.ndarray, p_seen: np.ndarray) -> None:
        """Particle weights (eqs 28-30), position estimate (eq 33) and resampling (eq 34)."""
        if obs.shape[0] and _max(p_seen) > 0.0:
            if self._p is None:
                self.log_likelihood(obs)
            mix = _einsum("qnf,nq->nf", self._p, p_pair)                 # sum_q P_s(q) p(O_q | x_f)
            F = self.F
            scale, floor = [], []
            for ps, total in zip(p_seen.tolist(), _add(mix, axis=1).tolist()):
                scale.append([ps / (1.0 if total <= 0.0 else total)])
                floor.append([(1.0 - ps) / F])
            mix *= np.array(scale)
            mix += np.array(floor)                                        # eqs 29-30
            mix *= self.w                                                 # eq 28
            mix /= _add(mix, axis=1, keepdims=True)
            self.w = mix
        self._estimate()
        self._resample()

    def _estimate(self) -> None:
        est = _einsum("knf,nf->nk", self.X[0:3], self.w)                 # eq 33
        norm = np.sqrt(_einsum("nk,nk->n", est, est))[:, None]
        if min(norm.ravel().tolist()) < 1e-9:  # particles spread evenly over the sphere: take the heaviest one
            heavy = self.X[0:3, np.arange(self.n), np.argmax(self.w, axis=1)].T
            est = np.where(norm < 1e-9, heavy, est)
            norm = np.sqrt(np.einsum("nk,nk->n", est, est))[:, None]
        self._est = est / norm

    def _resample(self) -> None:
        """Systematic resampling of the filters whose effective size is below ``n_min`` (eq 34)."""
        n_eff = (1.0 / _einsum("nf,nf->n", self.w, self.w)).tolist()
        if not min(n_eff) < self.n_min:
            return
        rows = np.flatnonzero(np.array(n_eff) < self.n_min)
        k, F = rows.size, self.F
        every = k == self.n
        cdf = np.cumsum(self.w if every else self.w[rows], axis=1)
        cdf /= cdf[:, -1:]
        offset = 2.0 * np.arange(k)[:, None]       # rows of the cdf laid end to end, 2 apart
        u = (self.rng.random((k, 1)) + self._steps) / F + offset
        idx = np.searchsorted((cdf + offset).ravel(), u.ravel(), side="right").reshape(k, F)
        idx -= (np.arange(k) * F)[:, None]
        np.minimum(idx, F - 1, out=idx)
        idx += (rows * F)[:, None]                 # index into the (9, n F) particles
        picked = np.take(self.X.reshape(9, self.n * F), idx, axis=1)
        # in place, so that the particles keep their memory layout
        if every:
            self.X[...] = picked
            self.w[...] = 1.0 / F
        else:
            self.X[:, rows] = picked
            self.w[rows] = 1.0 / F

    def positions(self) -> np.ndarray:
        return self._est

    def speeds(self) -> np.ndarray:
        """``(n,)`` angular speed of each track's weighted mean particle velocity, rad/s."""
        v = _einsum("knf,nf->nk", self.X[3:6], self.w)
        return np.sqrt(_einsum("nk,nk->n", v, v))

    # ------------------------------------------------------------------------------------------------
    def spawn(self, direction: np.ndarray) -> None:
        """A new filter around ``direction``; velocities from each state's stationary law (std beta)."""
        F = self.F
        state = self.cum_ratios.searchsorted(self.rng.random(F), side="right")
        x = np.empty((9, 1, F))
        x[0:3, 0] = direction[:, None] + self.spawn_spread * self.rng.standard_normal((3, F))
        x[3:6, 0] = self.beta[state] * self.rng.standard_normal((3, F))
        x[6:9, 0] = self.motion[:, state]
        _normalise(x[0:3], x[3:6])
        self.X = np.concatenate([self.X, x], axis=1)
        self.w = np.concatenate([self.w, np.full((1, F), 1.0 / F)])
        self._est = np.concatenate([self._est, direction[None, :] / np.linalg.norm(direction)])
        self._p = None

    def snapshot(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of filter ``k``'s particles, weights and estimate (for :class:`~.tracker.TrackerCore`'s revival)."""
        return self.X[:, k:k + 1].copy(), self.w[k:k + 1].copy(), self._est[k:k + 1].copy()

    def restore(self, snapshot: tuple[np.ndarray, np.ndarray, np.ndarray], frames: int) -> None:
        """Append a filter of :meth:`snapshot`, its particles predicted over ``frames`` frames (eqs 7-10)."""
        one = copy.copy(self)
        one.X, one.w, one._est = (np.ascontiguousarray(a) for a in snapshot)
        for _ in range(frames):
            one.predict()
        one._estimate()
        self.X = np.concatenate([self.X, one.X], axis=1)
        self.w = np.concatenate([self.w, one.w])
        self._est = np.concatenate([self._est, one._est])
        self._p = None

    def advance(self, snapshot: tuple[np.ndarray, np.ndarray, np.ndarray],
                frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A :meth:`snapshot` whose particles are predicted over ``frames`` frames (eqs 7-10)."""
        one = copy.copy(self)
        one.X, one.w, one._est = (np.ascontiguousarray(a).copy() for a in snapshot)
        one._p = None
        for _ in range(frames):
            one.predict()
        one._estimate()
        return one.X, one.w, one._est

    def log_density(self, snapshot: tuple[np.ndarray, np.ndarray, np.ndarray],
                    obs: np.ndarray) -> tuple[np.ndarray, float]:
        """Log density per steradian of a new track's first observation of a :meth:`snapshot`'s source,
        ``(Q,)`` at ``obs`` ``(Q, 3)``, and its peak: the particle cloud's Gaussian fit in the tangent plane at
        its estimate, with the scatter of a first observation (``spawn_spread``, as a new track's cloud)."""
        X, w, est = snapshot
        u = est[0] / np.linalg.norm(est[0])
        basis = _basis_at(u)                                       # (2, 3)
        pts = basis @ X[0:3, 0]                                     # (2, F) tangent coordinates
        mean = pts @ w[0]
        d = pts - mean[:, None]
        cov = (d * w[0]) @ d.T + self.spawn_spread ** 2 * np.eye(2)
        proj = obs @ basis.T                                       # (Q, 2)
        theta = np.arccos(np.clip(obs @ u, -1.0, 1.0))
        norm = np.maximum(np.linalg.norm(proj, axis=1), 1e-300)
        e = proj * (theta / norm)[:, None] - mean                  # azimuthal-equidistant coordinates
        maha = np.einsum("qi,ij,qj->q", e, np.linalg.inv(cov), e)
        peak = -math.log(2.0 * math.pi) - 0.5 * math.log(float(np.linalg.det(cov)))
        return peak - 0.5 * maha, peak

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """``(n, 6)`` weighted mean states (direction, velocity) and ``(n, 6, 6)`` covariances of the particles."""
        s = self.X[0:6]                                            # (6, n, F)
        mean = _einsum("knf,nf->nk", s, self.w)
        d = s - mean.T[:, :, None]
        cov = _einsum("inf,jnf,nf->nij", d, d, self.w)
        return mean, cov

    def remove(self, keep: np.ndarray) -> None:
        # Contiguous, so that predict()'s flat view of the motion states writes into X itself (the
        # fancy index alone can give a transposed layout, where that view would be a lost copy).
        self.X = np.ascontiguousarray(self.X[:, keep])
        self.w = self.w[keep]
        self._est = self._est[keep]
        self._p = None


def make_particle_tracker(particles: int = 500, dt: float = 512 / 48000, rng: np.random.Generator | None = None,
                          *, lifecycle: Lifecycle = Lifecycle(), hypotheses: Hypotheses = Hypotheses(),
                          observability: Observability = Observability(), revival: Revival = Revival(),
                          merge: Merge = Merge(), handover: Handover = Handover(), **bank_options) -> TrackerCore:
    """A particle-filter multi-source tracker: call ``.step(potentials_frame)`` for each frame.

    The groups go to :class:`~.tracker.TrackerCore` as they are, ``bank_options`` to :class:`ParticleBank`
    (``alpha``, ``beta``, ``ratios``, ...).
    """
    bank = ParticleBank(particles, dt, rng=rng if rng is not None else np.random.default_rng(0), **bank_options)
    return TrackerCore(bank, dt, lifecycle=lifecycle, hypotheses=hypotheses, observability=observability,
                       revival=revival, merge=merge, handover=handover)


class ParticleStates(Group):
    """The particles' motion states of Table 1 and how often a particle changes state."""

    stationary = Param(list[float], default=[2.0, 0.04], names=("alpha", "beta"), ge=0, unit="1/s",
                       doc="damping alpha and excitation beta of the stationary state (Table 1)")
    constant_velocity = Param(list[float], default=[0.05, 0.5], names=("alpha", "beta"), ge=0, unit="1/s",
                              doc="damping alpha and excitation beta of the constant-velocity state (library value)")
    excitation = Param(list[float], default=[0.5, 0.2], names=("alpha", "beta"), ge=0, unit="1/s",
                       doc="damping alpha and excitation beta of the excitation state (Table 1)")
    state_ratios = Param(list[float], default=[0.1, 0.4, 0.5], ge=0,
                         names=("stationary", "constant_velocity", "excitation"),
                         doc="share of particles in each motion state (normalised; their sum must be > 0)")
    state_switch_rate = Param(float, default=2.8, ge=0, unit="1/s",
                              doc="rate at which a particle redraws its motion state")

    def check(self) -> list[tuple[str, str]]:
        if sum(self.state_ratios) <= 0:
            return [("state_ratios", f"needs a positive sum, got {self.state_ratios!r}: no particle would have a "
                                     "motion state")]
        return []


# Why the particle filter accepts, and does not use, the Kalman filter's lines of the Motion group.
_KALMAN_ONLY = {
    "motion": "its velocity models are the three states of Table 1 (stationary, constant_velocity, excitation); "
              "the excitation state is this same damped random walk, with the same default",
    "still_motion": "its still model is the stationary state of Table 1 (stationary), which every filter has "
                    "and whose particles gain weight when the source stands still; the IMM's values, measured "
                    "with the Kalman filter, are not carried over to it",
    "model_switch_rate": "a particle redraws its state at state_switch_rate (the library's 2.8/s) instead of "
                         "the IMM's Markov switch",
}


class ParticleFilter(TrackerBlock):
    """Track potential sources with one particle filter per source (ManyEars, paper eqs 7-34).

    Positions and velocities live on the unit sphere; every assignment of the potential sources to
    false alarms, new sources and tracked sources is weighed in the log domain, with gating, so that
    the cost stays bounded as Q and the number of sources grow.  Output rows keep their slot for the
    life of a track; ``id`` is -1 in empty slots.
    """

    particles = Param(int, default=500, ge=10, le=100000, doc="particles F per tracked source")
    resample_threshold = Param(float, default=0.7, gt=0, le=1,
                               doc="resample when the effective particle count < this x F (eq 34)")
    likelihood_tail = Param(float, default=0.0, ge=0, le=1,
                            doc="weight of eq 31's broad term 0.02 exp(-0.4 d) (paper 0.02; see docs)")
    states = Uses(ParticleStates)
    motion_model = Uses(Motion, ignored=_KALMAN_ONLY)

    @property
    def cost(self) -> float:
        """Relative CPU per frame (flowears.stages): about 5 for 500 particles, the bookkeeping 1 of it."""
        return 1.0 + 4.0 * self.particles / 500

    def make_bank(self, dt: float, rng: np.random.Generator) -> ParticleBank:
        states = self.states
        motion = [states.stationary, states.constant_velocity, states.excitation]
        return ParticleBank(self.particles, dt, alpha=[m[0] for m in motion], beta=[m[1] for m in motion],
                            ratios=list(states.state_ratios), switch_rate=states.state_switch_rate,
                            spawn_spread=math.radians(self.motion_model.spawn_spread),
                            resample_threshold=self.resample_threshold, tail=self.likelihood_tail, rng=rng)


__all__ = ["ParticleFilter", "ParticleBank", "ParticleStates", "likelihood_kernel", "make_particle_tracker"]
