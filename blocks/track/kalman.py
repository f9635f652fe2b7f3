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
"""

from __future__ import annotations

import math

import numpy as np

from flowears.params import Param

from .base import TrackerBlock
from .tracker import TrackerConfig, TrackerCore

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
    """

    def __init__(self, dt: float, alpha: float = 0.5, beta: float = 0.2, observation_std: float = 0.035,
                 observation_mass: float = 0.0185, spawn_spread: float = 0.09) -> None:
        a = math.exp(-alpha * dt)
        b = beta * math.sqrt(1.0 - a * a)
        eye = np.eye(3)
        self.Fm = np.block([[eye, dt * a * eye], [np.zeros((3, 3)), a * eye]])
        g = np.concatenate([dt * b * eye, b * eye])                # noise enters the velocity, eq 8
        self.Qm = g @ g.T
        self.r2 = observation_std ** 2
        self._r2_eye = self.r2 * np.eye(3)
        self.log_mass = math.log(observation_mass)
        self.P0 = np.diag([spawn_spread ** 2] * 3 + [beta ** 2] * 3)
        self.x = np.zeros((0, 6))
        self.P = np.zeros((0, 6, 6))

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def predict(self) -> None:
        self.x = self.x @ self.Fm.T
        p = self.Fm @ self.P @ self.Fm.T
        p += self.Qm
        self.P = p
        self._project()

    def _project(self) -> None:
        """Position back on the unit sphere, velocity tangent to it (in place)."""
        pos, vel = self.x[:, :3], self.x[:, 3:]
        pos /= np.sqrt(_einsum("nk,nk->n", pos, pos))[:, None]
        vel -= _einsum("nk,nk->n", vel, pos)[:, None] * pos

    def log_likelihood(self, obs: np.ndarray) -> np.ndarray:
        """``(n, Q)`` log of ``observation_mass`` x the predicted Gaussian density per steradian."""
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
        u = self.x[:, :3]
        innov = obs[None, :, :] - u[:, None, :]                    # (n, Q, 3)
        P = self.P
        s = P[:, :3, :3] + self._r2_eye
        k = P[:, :, :3] @ _inv(s)                                  # (n, 6, 3)
        nu = _einsum("nq,nqk->nk", p_pair, innov)                  # combined innovation
        spread = _einsum("nq,nqi,nqj->nij", p_pair, innov, innov)
        spread -= nu[:, :, None] * nu[:, None, :]
        self.x += _einsum("nij,nj->ni", k, nu)
        kt = k.transpose(0, 2, 1)
        p_c = P - k @ s @ kt
        beta0 = (1.0 - p_seen)[:, None, None]
        p_c *= 1.0 - beta0
        P = beta0 * P
        P += p_c
        P += k @ spread @ kt
        P = P + P.transpose(0, 2, 1)
        P *= 0.5
        self.P = P
        self._project()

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

    def remove(self, keep: np.ndarray) -> None:
        self.x = self.x[keep]
        self.P = self.P[keep]


def make_kalman_tracker(slots: int = 8, dt: float = 512 / 48000, config: TrackerConfig | None = None,
                        **bank_options) -> TrackerCore:
    """A Kalman multi-source tracker: call ``.step(potentials_frame)`` for each frame."""
    return TrackerCore(KalmanBank(dt, **bank_options), config or TrackerConfig(), slots, dt)


class Kalman(TrackerBlock):
    """Track potential sources with one 6-state Kalman filter per source (as ODAS; same ports as
    ``track.ParticleFilter`` and the same log-domain assignment, creation and deletion)."""

    cost = 3.5  # relative CPU per frame, for flowears.stages

    motion = Param(list, default=[0.5, 0.2], doc="alpha (1/s), beta (1/s) of the velocity model")
    observation_std = Param(float, default=2.0, gt=0, le=90, unit="deg",
                            doc="standard deviation of a potential source around its source")
    observation_mass = Param(float, default=0.0185, gt=0, le=1,
                             doc="weight of a matched observation's density (eq 31's narrow-term mass)")
    spawn_spread = Param(float, default=5.0, gt=0, le=60, unit="deg",
                         doc="position standard deviation of a new filter")

    def make_bank(self, dt: float, rng: np.random.Generator) -> KalmanBank:
        alpha, beta = self._floats("motion", 2)
        if alpha < 0 or beta <= 0:
            self._bad("motion", "needs alpha >= 0 and beta > 0")
        return KalmanBank(dt, alpha=alpha, beta=beta, observation_std=math.radians(self.observation_std),
                          observation_mass=self.observation_mass, spawn_spread=math.radians(self.spawn_spread))


__all__ = ["Kalman", "KalmanBank", "make_kalman_tracker"]
