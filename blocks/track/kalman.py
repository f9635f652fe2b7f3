"""Kalman-filter tracking of sound sources (ODAS's alternative to the particle filter).

Each source is a 6-state filter (position and velocity in the array frame, the position kept on the
unit sphere).  The multi-source logic is the particle filter's (:class:`~.tracker.TrackerCore`): the
same assignment posteriors in the log domain, the same creation, confirmation and deletion, so that
``track.Kalman`` replaces ``track.ParticleFilter`` by changing one line of a graph.

Motion: the velocity follows the same damped random walk as the particles of the paper (eqs 7-10),
``v_l = a v_{l-1} + b n`` with ``a = exp(-alpha dT)``, ``b = beta sqrt(1 - a^2)``, and
``x_l = x_{l-1} + dT v_l``; so ``beta`` is the standard deviation of the velocity (1/s on the unit
sphere) and ``1/alpha`` its correlation time.

Observation: ``O = x + noise`` with isotropic standard deviation ``observation_std``.  With the
``P_s(q)`` of the assignment, each filter is corrected by probabilistic data association (PDA): the
innovations are averaged with those weights and the covariance grows by their spread.

Likelihood for the assignment (eq 17): the predicted direction's Gaussian in azimuthal-equidistant
coordinates of its tangent plane (a density per steradian, so that it compares with the uniform
``1/(4 pi)`` of false alarms), times ``observation_mass`` (0.0185, the mass on the sphere of the
two narrow terms of eq 31): both trackers then put the same weight on a matched observation against
the false-alarm and new-source hypotheses, and ``p_false``, ``p_new`` and ``new_threshold`` carry over.

Optional interacting multiple models (IMM, ``still``): each track runs two filters, the motion model
above and a "still" one (a much smaller velocity deviation), with a Markov switch between them at
``switch_rate`` per second.  Each frame: the two filters' states are mixed by the model probabilities,
each is predicted with its own model and corrected with the same PDA weights, the model probabilities
are updated from each model's likelihood of the associated observations, and the track's estimate (what
the assignment, positions and speeds see) is the probability-weighted mean.  A static talker then gets
the still model's narrow averaging of the reverberation's wander, a moving one the motion model's lag.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from flowears.blocks import native
from flowears.blocks.native import address as _addr
from flowears.groups import Uses
from flowears.params import Param

from .base import TrackerBlock
from .groups import Handover, Hypotheses, Lifecycle, Merge, Motion, Observability, Revival
from .tracker import TrackerCore

LOG_2PI = math.log(2.0 * math.pi)

try:  # the C function behind np.einsum and np.linalg.inv: the same results without the Python wrappers
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover
    _einsum = np.einsum
try:
    from numpy.linalg import _umath_linalg

    def _inv(a: np.ndarray) -> np.ndarray:
        return _umath_linalg.inv(a, signature="d->d")
except ImportError:  # pragma: no cover
    _inv = np.linalg.inv


def _tangent_basis(u: np.ndarray) -> np.ndarray:
    """``(n, 2, 3)`` orthonormal vectors perpendicular to each unit vector of ``u`` ``(n, 3)``.

    ``e1 = ref x u`` with ``ref = z`` (or ``x`` near the poles), normalised; ``e2 = u x e1``.  Per track
    in Python floats (a few tracks: cheaper than a dozen numpy calls), the norm by the same einsum as
    before so that the rounding does not change.
    """
    rows = u.tolist()
    e1 = [(0.0, -z, y) if abs(z) >= 0.9 else (-y, x, 0.0) for x, y, z in rows]
    raw = np.array(e1)
    norms = np.sqrt(_einsum("nk,nk->n", raw, raw)).tolist()
    basis = []
    for (x, y, z), (a, b, c), m in zip(rows, e1, norms):
        a, b, c = a / m, b / m, c / m
        basis.append(((a, b, c), (y * c - z * b, z * a - x * c, x * b - y * a)))
    return np.array(basis)


def _motion_model(dt: float, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition ``(6, 6)`` and process noise ``(6, 6)`` of the damped velocity random walk."""
    a = math.exp(-alpha * dt)
    b = beta * math.sqrt(1.0 - a * a)
    eye = np.eye(3)
    fm = np.block([[eye, dt * a * eye], [np.zeros((3, 3)), a * eye]])
    g = np.concatenate([dt * b * eye, b * eye])                    # noise enters the velocity, eq 8
    return fm, g @ g.T


def _log_density(u: np.ndarray, cov: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """``(n, Q)`` log Gaussian density per steradian of ``obs`` ``(Q, 3)`` around ``u`` ``(n, 3)``.

    Vectorised form of :meth:`KalmanBank.log_likelihood` without the mass: azimuthal-equidistant
    coordinates in each tangent plane, ``cov`` ``(n, 3, 3)`` (position covariance plus observation noise)
    projected on it.
    """
    basis = _tangent_basis(u)                                      # (n, 2, 3)
    theta = np.arccos(np.clip(u @ obs.T, -1.0, 1.0))               # (n, Q)
    proj = basis @ obs.T                                           # (n, 2, Q)
    norm = np.sqrt(_einsum("niq,niq->nq", proj, proj))
    e = proj * (theta / np.maximum(norm, 1e-300))[:, None, :]      # (n, 2, Q)
    s = basis @ cov @ basis.transpose(0, 2, 1)                     # (n, 2, 2)
    a, b, d = s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]
    det = a * d - b * b
    maha = (d[:, None] * e[:, 0] ** 2 - 2.0 * b[:, None] * e[:, 0] * e[:, 1] + a[:, None] * e[:, 1] ** 2) / det[:, None]
    return -0.5 * maha - LOG_2PI - 0.5 * np.log(det)[:, None]


class KalmanBank:
    """The Kalman filters of all tracked sources: states ``(n, 6)``, covariances ``(n, 6, 6)``.

    Parameters
    ----------
    dt : float
        Seconds between updates.
    alpha, beta : float
        Velocity damping (1/s) and velocity standard deviation (1/s) of the motion model.
    observation_std : float
        Standard deviation of an observation around the source (unit-sphere units, about radians).
    observation_mass : float
        Scale of the assignment likelihood (see the module documentation).
    spawn_spread : float
        Standard deviation of a new filter's position (about radians).
    still : (float, float) or None
        ``alpha, beta`` (1/s) of a second, still model: interacting multiple models (module docs); None: off.
    switch_rate : float
        Markov switch rate between the two models (1/s), with ``still``.
    """

    def __init__(self, dt: float, alpha: float = 0.5, beta: float = 0.2, observation_std: float = 0.035,
                 observation_mass: float = 0.0185, spawn_spread: float = 0.09,
                 still: tuple[float, float] | None = None, switch_rate: float = 0.005) -> None:
        self.Fm, self.Qm = _motion_model(dt, alpha, beta)
        self.r2 = observation_std ** 2
        self._r2_eye = self.r2 * np.eye(3)
        self.log_mass = math.log(observation_mass)
        self.P0 = np.diag([spawn_spread ** 2] * 3 + [beta ** 2] * 3)
        self._spawn_eye = spawn_spread ** 2 * np.eye(3)
        self.x = np.zeros((0, 6))
        self.P = np.zeros((0, 6, 6))
        self.imm = still is not None
        if self.imm:
            # models m = 0 (motion) and 1 (still): per-model states (2, n, 6), covariances (2, n, 6, 6),
            # probabilities (n, 2); the Markov chain switches with probability 1 - exp(-rate dt) per frame
            f1, q1 = _motion_model(dt, *still)
            self.F2 = np.stack([self.Fm, f1])
            self.Q2 = np.stack([self.Qm, q1])
            self.P02 = np.stack([self.P0, np.diag([spawn_spread ** 2] * 3 + [still[1] ** 2] * 3)])
            p = -math.expm1(-switch_rate * dt)
            self.Pi = np.array([[1.0 - p, p], [p, 1.0 - p]])     # Pi[i, j] = P(model j now | model i before)
            self.xm = np.zeros((2, 0, 6))
            self.Pm = np.zeros((2, 0, 6, 6))
            self.mu = np.zeros((0, 2))

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def _lib(self):
        """The C kernels (``_kalman.c``) for the two-model bank, or None (one model, or not built)."""
        return native.library() if self.imm else None

    def _c_state(self) -> None:
        """The models' arrays as C-order float64 blocks (a removal's gather may leave them strided)."""
        self.xm, self.Pm, self.mu = (np.ascontiguousarray(a, dtype=np.float64) for a in (self.xm, self.Pm, self.mu))

    def predict(self) -> None:
        if self.imm:
            lib = self._lib()
            if lib is not None:
                if self.n:
                    self._c_state()
                    x, P = np.empty((self.n, 6)), np.empty((self.n, 6, 6))
                    native.check(lib.flowears_kalman_imm_predict(self.n, _addr(self.xm), _addr(self.Pm),
                                                                 _addr(self.mu), _addr(self.F2),
                                                                 _addr(self.Q2), _addr(self.Pi),
                                                                 _addr(x), _addr(P)))
                    self.x, self.P = x, P
                return
            self._imm_predict()
            return
        self.x = self.x @ self.Fm.T
        p = self.Fm @ self.P @ self.Fm.T
        p += self.Qm
        self.P = p
        self._project()

    def _project(self, x: np.ndarray | None = None) -> None:
        """Position back on the unit sphere, velocity tangent to it (in place; default: ``self.x``)."""
        x = self.x if x is None else x
        pos, vel = x[:, :3], x[:, 3:]
        pos /= np.sqrt(_einsum("nk,nk->n", pos, pos))[:, None]
        vel -= _einsum("nk,nk->n", vel, pos)[:, None] * pos

    # interacting multiple models ------------------------------------------------------------------
    def _imm_predict(self) -> None:
        """Mixing of the two models' filters, per-model prediction, combined prediction."""
        if not self.n:
            return
        c = self.mu @ self.Pi                                      # (n, 2) predicted model probabilities
        w = self.mu[:, :, None] * self.Pi[None, :, :] / np.maximum(c, 1e-300)[:, None, :]   # (n, i, j)
        x0 = _einsum("nij,ink->jnk", w, self.xm)                   # (2, n, 6) mixed initial states
        for j in range(2):   # per model: einsum's output is laid out track-major, so a reshape would copy
            self._project(x0[j])
        d = self.xm[:, None] - x0[None]                            # (i, j, n, 6)
        p0 = _einsum("nij,inab->jnab", w, self.Pm)
        p0 += _einsum("nij,ijna,ijnb->jnab", w, d, d)
        xp = _einsum("jab,jnb->jna", self.F2, x0)
        pp = self.F2[:, None] @ p0 @ self.F2.transpose(0, 2, 1)[:, None]
        pp += self.Q2[:, None]
        for j in range(2):
            self._project(xp[j])
        self.xm, self.Pm, self.mu = xp, pp, c
        self._combine()

    def _combine(self) -> None:
        """The track estimate: probability-weighted mean of the models (position back on the sphere)."""
        x = _einsum("nj,jnk->nk", self.mu, self.xm)
        d = self.xm - x[None]
        P = _einsum("nj,jnab->nab", self.mu, self.Pm)
        P += _einsum("nj,jna,jnb->nab", self.mu, d, d)
        self._project(x)
        self.x, self.P = x, P

    def _imm_update(self, obs: np.ndarray, p_pair: np.ndarray, p_seen: np.ndarray) -> None:
        """Per-model PDA with the assignment's weights, model probabilities from their likelihoods."""
        n = self.n
        # model likelihood of the associated observations, relative to the combined prediction's (with
        # which the assignment computed p_pair): L_j = (1 - p_seen) + sum_q p_pair N_j(o_q) / N(o_q)
        # combined (rows :n) and per-model (model-major) densities in one call
        pos = np.concatenate([self.x[:, :3], self.xm[:, :, :3].reshape(2 * n, 3)])
        cov = np.concatenate([self.P[:, :3, :3], self.Pm[:, :, :3, :3].reshape(2 * n, 3, 3)])
        cov += self._r2_eye
        log_all = _log_density(pos, cov, obs)                     # (3n, Q)
        log_c, log_m = log_all[:n], log_all[n:].reshape(2, n, -1)
        ratio = np.exp(np.minimum(log_m - log_c[None], 50.0))     # (2, n, Q)
        lik = (1.0 - p_seen)[None] + _einsum("nq,jnq->jn", p_pair, ratio)                      # (2, n)
        mu = self.mu * lik.T
        total = mu.sum(axis=1, keepdims=True)
        ok = total[:, 0] > 0.0
        mu[ok] /= total[ok]
        mu[~ok] = self.mu[~ok]
        x2, p2 = self._pda(self.xm.reshape(2 * n, 6).copy(), self.Pm.reshape(2 * n, 6, 6), obs,
                           np.concatenate([p_pair, p_pair]), np.concatenate([p_seen, p_seen]))
        self._project(x2)
        self.xm, self.Pm, self.mu = x2.reshape(2, n, 6), p2.reshape(2, n, 6, 6), mu
        self._combine()

    def log_likelihood(self, obs: np.ndarray) -> np.ndarray:
        """``(n, Q)`` log of ``observation_mass`` x the predicted Gaussian density per steradian."""
        lib = self._lib()
        if lib is not None:
            x, P = np.ascontiguousarray(self.x, np.float64), np.ascontiguousarray(self.P, np.float64)
            o = np.ascontiguousarray(obs, np.float64)
            out = np.empty((self.n, o.shape[0]))
            native.check(lib.flowears_kalman_log_likelihood(self.n, o.shape[0], _addr(x), _addr(P),
                                                            self.r2, self.log_mass, _addr(o), _addr(out)))
            return out
        return self._log_likelihood_numpy(obs)

    def _log_likelihood_numpy(self, obs: np.ndarray) -> np.ndarray:
        u = self.x[:, :3]
        basis = _tangent_basis(u)                                  # (n, 2, 3)
        cos = u @ obs.T                                            # (n, Q)
        np.maximum(cos, -1.0, out=cos)
        np.minimum(cos, 1.0, out=cos)
        theta = np.arccos(cos).tolist()
        proj = basis @ obs.T                                       # (n, 2, Q)
        norm = np.sqrt(_einsum("niq,niq->nq", proj, proj)).tolist()
        s = (basis @ (self.P[:, :3, :3] + self._r2_eye) @ basis.transpose(0, 2, 1)).tolist()   # (n, 2, 2)
        dets = [a * d - b * b for (a, b), (_, d) in s]
        half_log_det = (0.5 * np.log(np.array(dets))).tolist()
        # per pair in floats: azimuthal-equidistant coordinates (the direction of the projection, at
        # distance theta) and their Mahalanobis distance in the 2 x 2 covariance s
        log_mass, out = self.log_mass, []
        for ((a, b), (_, d)), det, hl, (p1, p2), th, nm in zip(s, dets, half_log_det, proj.tolist(), theta, norm):
            row = []
            for x1, x2, t, m in zip(p1, p2, th, nm):
                r = t / max(m, 1e-300)
                u1, u2 = x1 * r, x2 * r
                maha = (d * u1 * u1 - 2.0 * b * u1 * u2 + a * u2 * u2) / det
                row.append(log_mass - 0.5 * maha - LOG_2PI - hl)
            out.append(row)
        return np.array(out)

    def update(self, obs: np.ndarray, p_pair: np.ndarray, p_seen: np.ndarray) -> None:
        """PDA correction of each filter with the assignment probabilities ``p_pair`` ``(n, Q)``."""
        if not obs.shape[0] or not np.maximum.reduce(p_seen) > 0.0:
            return
        if self.imm:
            lib = self._lib()
            if lib is None:
                self._imm_update(obs, p_pair, p_seen)
                return
            self._c_state()
            # new arrays for the combined estimate (positions() handed out before stay as they were)
            x, P = np.array(self.x, np.float64, order="C"), np.array(self.P, np.float64, order="C")
            o = np.ascontiguousarray(obs, np.float64)
            pair = np.ascontiguousarray(p_pair, np.float64)
            seen = np.ascontiguousarray(p_seen, np.float64)
            native.check(lib.flowears_kalman_imm_update(self.n, o.shape[0], _addr(x), _addr(P),
                                                        _addr(self.xm), _addr(self.Pm), _addr(self.mu),
                                                        self.r2, _addr(o), _addr(pair), _addr(seen)))
            self.x, self.P = x, P
            return
        self.x, self.P = self._pda(self.x, self.P, obs, p_pair, p_seen)
        self._project()

    def _pda(self, x: np.ndarray, P: np.ndarray, obs: np.ndarray, p_pair: np.ndarray,
             p_seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """PDA-corrected states ``(n, 6)`` and covariances ``(n, 6, 6)`` (``x`` is updated in place)."""
        u = x[:, :3]
        innov = obs[None, :, :] - u[:, None, :]                    # (n, Q, 3)
        s = P[:, :3, :3] + self._r2_eye
        k = P[:, :, :3] @ _inv(s)                                  # (n, 6, 3)
        nu = _einsum("nq,nqk->nk", p_pair, innov)                  # combined innovation
        spread = _einsum("nq,nqi,nqj->nij", p_pair, innov, innov)
        spread -= nu[:, :, None] * nu[:, None, :]
        x += _einsum("nij,nj->ni", k, nu)
        kt = k.transpose(0, 2, 1)
        p_c = P - k @ s @ kt
        beta0 = (1.0 - p_seen)[:, None, None]
        p_c *= 1.0 - beta0
        P = beta0 * P
        P += p_c
        P += k @ spread @ kt
        P = P + P.transpose(0, 2, 1)
        P *= 0.5
        return x, P

    def positions(self) -> np.ndarray:
        return self.x[:, :3]

    def speeds(self) -> np.ndarray:
        """``(n,)`` angular speed of each track's estimate, rad/s."""
        v = self.x[:, 3:]
        return np.sqrt(np.einsum("nk,nk->n", v, v))

    def spawn(self, direction: np.ndarray) -> None:
        d = direction / np.linalg.norm(direction)
        self.x = np.concatenate([self.x, np.concatenate([d, np.zeros(3)])[None]])
        self.P = np.concatenate([self.P, self.P0[None]])
        if self.imm:
            self.xm = np.concatenate([self.xm, np.broadcast_to(self.x[-1], (2, 1, 6))], axis=1)
            self.Pm = np.concatenate([self.Pm, self.P02[:, None]], axis=1)
            self.mu = np.concatenate([self.mu, [[0.5, 0.5]]])
            self._combine()

    def snapshot(self, k: int) -> dict[str, np.ndarray]:
        """Copies of filter ``k``'s arrays (for :class:`~.tracker.TrackerCore`'s revival)."""
        out = {"x": self.x[k:k + 1].copy(), "P": self.P[k:k + 1].copy()}
        if self.imm:
            out.update(xm=self.xm[:, k:k + 1].copy(), Pm=self.Pm[:, k:k + 1].copy(), mu=self.mu[k:k + 1].copy())
        return out

    def restore(self, snapshot: dict[str, np.ndarray], frames: int) -> None:
        """Append a filter of :meth:`snapshot`, predicted over ``frames`` frames without observations."""
        one = self._alone(snapshot)
        for _ in range(frames):
            one.predict()
        self.x = np.concatenate([self.x, one.x])
        self.P = np.concatenate([self.P, one.P])
        if self.imm:
            self.xm = np.concatenate([self.xm, one.xm], axis=1)
            self.Pm = np.concatenate([self.Pm, one.Pm], axis=1)
            self.mu = np.concatenate([self.mu, one.mu])

    def advance(self, snapshot: dict[str, np.ndarray], frames: int) -> dict[str, np.ndarray]:
        """A :meth:`snapshot` predicted over ``frames`` frames without observations (a new dict)."""
        one = self._alone(snapshot)
        for _ in range(frames):
            one.predict()
        return {name: getattr(one, name) for name in snapshot}

    def log_density(self, snapshot: dict[str, np.ndarray], obs: np.ndarray) -> tuple[np.ndarray, float]:
        """Log density per steradian of a new track's first observation of a :meth:`snapshot`'s source.

        Returns ``(Q,)`` at the unit vectors ``obs`` ``(Q, 3)`` and the density's peak (its value at the
        estimate): the predicted position's Gaussian with the scatter of a first observation added, the
        ``spawn_spread`` a new track starts with (a talker heard again after a pause is first heard as
        roughly as a new one, not within the steady observation noise).
        """
        one = self._alone(snapshot, copy_arrays=False)      # read only
        if self.imm:
            # the two motion models' predictions, weighted by their probabilities: a walker who goes quiet is
            # where the moving model says even while the still one dominates (one moment-matched Gaussian would
            # keep the talker where it stopped, with the narrow spread of the still model)
            means = one.xm[:, 0, :3]                                         # (2, 3)
            cov = one.Pm[:, 0, :3, :3] + self._spawn_eye                     # (2, 3, 3)
            log_mu = np.log(np.maximum(one.mu[0], 1e-300))[:, None]          # (2, 1)
            at_obs = np.logaddexp.reduce(_log_density(means, cov, obs) + log_mu, axis=0)
            peak = float(np.max(np.logaddexp.reduce(_log_density(means, cov, means) + log_mu, axis=0)))
            return at_obs, peak
        cov = one.P[:, :3, :3] + self._spawn_eye
        at_obs = _log_density(one.x[:, :3], cov, obs)[0]
        basis = _tangent_basis(one.x[:, :3])[0]
        s = basis @ cov[0] @ basis.T
        return at_obs, -LOG_2PI - 0.5 * math.log(float(np.linalg.det(s)))

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """``(n, 6)`` states (direction, velocity) and ``(n, 6, 6)`` covariances of the tracks."""
        return self.x, self.P

    def _alone(self, snapshot: dict[str, np.ndarray], copy_arrays: bool = True) -> KalmanBank:
        """A bank holding only a snapshot's filter (copies of its arrays, unless only read)."""
        one = copy.copy(self)
        for name, value in snapshot.items():
            setattr(one, name, value.copy() if copy_arrays else value)
        return one

    def remove(self, keep: np.ndarray) -> None:
        self.x = self.x[keep]
        self.P = self.P[keep]
        if self.imm:
            self.xm = self.xm[:, keep]
            self.Pm = self.Pm[:, keep]
            self.mu = self.mu[keep]


def make_kalman_tracker(dt: float = 512 / 48000, *, lifecycle: Lifecycle = Lifecycle(),
                        hypotheses: Hypotheses = Hypotheses(), observability: Observability = Observability(),
                        revival: Revival = Revival(), merge: Merge = Merge(), handover: Handover = Handover(),
                        **bank_options) -> TrackerCore:
    """A Kalman multi-source tracker: call ``.step(potentials_frame)`` for each frame.

    The groups go to :class:`~.tracker.TrackerCore` as they are, ``bank_options`` to :class:`KalmanBank`
    (``alpha``, ``beta``, ``still``, ...).
    """
    return TrackerCore(KalmanBank(dt, **bank_options), dt, lifecycle=lifecycle, hypotheses=hypotheses,
                       observability=observability, revival=revival, merge=merge, handover=handover)


class Kalman(TrackerBlock):
    """Track potential sources with one 6-state Kalman filter per source (as ODAS; same ports as
    ``track.ParticleFilter`` and the same log-domain assignment, creation and deletion)."""

    random = False

    @property
    def cost(self) -> float:
        """Relative CPU per frame (flowears.stages): the two-model (IMM) mode costs about three times one model."""
        return 3.5 if self.still_motion is None else 9.0

    observation_std = Param(float, default=2.0, gt=0, le=90, unit="deg",
                            doc="standard deviation of a potential source around its source")
    observation_mass = Param(float, default=0.0185, gt=0, le=1,
                             doc="weight of a matched observation's density (eq 31's narrow-term mass)")
    motion_model = Uses(Motion)

    def make_bank(self, dt: float, rng: np.random.Generator | None) -> KalmanBank:
        model = self.motion_model
        alpha, beta = model.motion
        still = None if model.still_motion is None else tuple(model.still_motion)
        return KalmanBank(dt, alpha=alpha, beta=beta, observation_std=math.radians(self.observation_std),
                          observation_mass=self.observation_mass, spawn_spread=math.radians(model.spawn_spread),
                          still=still, switch_rate=model.model_switch_rate)


__all__ = ["Kalman", "KalmanBank", "make_kalman_tracker"]
