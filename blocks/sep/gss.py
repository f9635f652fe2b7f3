"""Geometric source separation (GSS) per frequency bin: ManyEars eqs 35-42, Parra & Alvino 2002.

The unmixing matrices ``W[k]`` (one per bin, sources x microphones) separate
``Y = W X`` (eq 35). Each frame they take one gradient step on the decorrelation
cost ``J1 = ||Ryy - diag(Ryy)||^2`` with instantaneous covariances (eqs 36, 40-42),
the geometric cost ``J2 = ||W A - I||^2`` that keeps a unit response towards each
tracked direction and nulls towards the others (eqs 37-38), and a shrinkage
``(1 - lambda mu) W`` that bounds the white-noise gain (eq 39).

What differs from the paper (docs/blocks/separation.md gives the reasons):

* The step is normalised so that one ``mu`` means the same adaptation speed for any
  number of microphones and any signal level: in the coordinates ``W sqrt(M)``,
  ``X / sqrt(M)``, ``A / sqrt(M)`` the geometric error ``W A - I`` of well
  separated sources shrinks by ``1 - 2 mu`` per frame, and the decorrelation step
  is level-invariant and weighted by ``j1_weight``. It is divided by the square of a
  running mean of ``||X||^2 / M`` rather than by the frame's own ``||X||^4`` (eq 39), so
  that loud frames weigh more than quiet ones, as in a covariance over time.
  In these units the paper's ``mu = 0.001, lambda = 0.5`` on its 8-microphone cube
  are ``mu = 0.008, j1_weight = 1/64, regularization = 0.0625``.
* ``E Y`` is computed as ``Y * (sum_r |Y_r|^2 - |Y|^2)``, which is what the product
  ``(Ryy - diag Ryy) Y`` reduces to, without S x S matrices.
* A new source's row is initialised with the regularised pseudo-inverse of ``A``,
  the fixed point of the geometric and shrinkage terms, rather than delay-and-sum.
* Delays are fractional, from the localizers' propagation model (``NearField``: plane waves, or point
  sources at ``source_distance`` from the microphones' centroid; blocks/geometry.py); every bin (DC and
  Nyquist included) is processed once; the DC and Nyquist outputs are made real.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from flowears.block import RunContext
from flowears.blocks import native
from flowears.blocks.native import address as _addr
from flowears.blocks.sep.base import Separator
from flowears.blocks.sep.steering import (
    Steering,
    slot_changes,
    slot_runs,
)
from flowears.params import Param

# Floor of ||X||^2 / M in the decorrelation step: keeps silent bins finite without changing the
# normalisation of any audible signal (16-bit quantisation noise alone gives ~1e-6 with N = 1024).
_NORM_FLOOR = np.float32(1e-15)
_CHUNK = 4  # frames whose steering vectors are computed at once (more: slower, out of the CPU cache)


def adapt_per_bin(w: np.ndarray, a: np.ndarray, x: np.ndarray, mu: float, j1_weight: float,
                  regularization: float, power: np.ndarray | None = None) -> np.ndarray:
    """Eqs 35-42 written bin by bin with matrices, as in the paper: the readable reference.

    Same arguments and result as :meth:`GeometricSourceSeparation.adapt` (``w`` updated in
    place), 100 times slower; the tests and the benchmark compare the two.
    """
    n, m, k_total = w.shape
    y_all = np.zeros((n, k_total), np.complex64)
    for k in range(k_total):
        wk = w[:, :, k].astype(np.complex128)            # (S, M)
        ak = a[:, :, k].T.astype(np.complex128)          # (M, S): columns are steering vectors
        xk = x[:, k].astype(np.complex128)[:, None]      # (M, 1)
        yk = wk @ xk                                      # eq 35
        rss = yk @ yk.conj().T                            # eq 41
        e = rss - np.diag(np.diag(rss))                   # eq 42
        px = float((xk.conj().T @ xk).real[0, 0]) / m if power is None else float(power[k])
        rxx_norm = max(px, float((yk.conj().T @ yk).real[0, 0]), float(_NORM_FLOOR))
        dj1 = 4 * (e @ wk @ xk) @ xk.conj().T             # eq 36
        dj2 = 2 * (wk @ ak - np.eye(n)) @ ak.conj().T     # eq 37
        step = (m * j1_weight / (m * m * rxx_norm ** 2)) * dj1 + dj2 / m
        w[:, :, k] = (1 - regularization * mu) * wk - mu * step   # eq 39, normalised
        y_all[:, k] = yk[:, 0]
    return y_all


class GeometricSourceSeparation:
    """Recursive GSS over track slots, vectorised over frequency bins.

    Parameters
    ----------
    steering : Steering
        Far-field steering vectors of the array (sets M and K).
    slots : int
        Number of track slots S.
    mu : float
        Normalised adaptation step per frame (see the module docstring).
    j1_weight : float
        Weight of the decorrelation gradient relative to the geometric one.
    regularization : float
        Shrinkage ``lambda``; the geometric solution is ``(A^H A / M + lambda/2 I)^-1 A^H / M``.
    init : {"pinv", "das"}
        How a new source's row starts: regularised pseudo-inverse or delay-and-sum.
    nyquist : bool
        Whether the last bin is the Nyquist bin (even N): its output is made real.
    norm_smoothing : float
        Per-frame smoothing of the microphone power that normalises the decorrelation step
        (0: the frame's own power, as eq 39).
    """

    def __init__(self, steering: Steering, slots: int, mu: float = 0.05, j1_weight: float = 1.0,
                 regularization: float = 0.25, init: str = "pinv", nyquist: bool = True,
                 norm_smoothing: float = 0.99) -> None:
        self.steering = steering
        self.s, self.m, self.k = slots, steering.m, steering.k
        self.mu, self.j1_weight, self.regularization = mu, j1_weight, regularization
        self.norm_smoothing = np.float32(norm_smoothing)
        self.init, self.nyquist = init, nyquist
        self.reset()

    def reset(self) -> None:
        """Forget every source: all slots empty, all rows zero."""
        self.w = np.zeros((self.s, self.m, self.k), np.complex64)
        self.ids = np.full(self.s, -1, np.int64)
        self.power = None   # running mean of ||X||^2 / M per bin, normalises the decorrelation step
        self._work: dict[int, dict] = {}

    # ------------------------------------------------------------------ pieces
    def initial_rows(self, a: np.ndarray) -> np.ndarray:
        """Initial unmixing rows for steering vectors ``a`` ``(S', M, K)``: ``(S', M, K)``."""
        m = self.m
        if self.init == "das":
            return (np.conj(a) / m).astype(np.complex64)
        ac = a.astype(np.complex128)
        gram = np.einsum("smk,rmk->ksr", ac.conj(), ac) / m          # (K, S', S') = A^H A / M
        # DC (and any bin where two directions coincide) is singular: a tiny floor keeps lambda = 0 usable.
        gram += max(self.regularization / 2, 1e-6) * np.eye(a.shape[0])
        inv = np.linalg.inv(gram)                                     # (K, S', S')
        return np.ascontiguousarray(np.einsum("ksr,rmk->smk", inv, ac.conj()) / m, dtype=np.complex64)

    def _buffers(self, n: int) -> dict[str, np.ndarray]:
        """Work arrays of :meth:`_adapt` for ``n`` active sources, allocated once per ``n``."""
        b = self._work.get(n)
        if b is None:
            m, k, c64 = self.m, self.k, np.complex64
            b = self._work[n] = {
                "prod": np.empty((n + 1, m, k), c64), "wv": np.empty((n, n + 1, k), c64),
                "coef": np.empty((n, n + 1, k), c64), "terms": np.empty((n + 2, m, k), c64),
                "v": np.empty((_CHUNK, n + 1, m, k), c64), "vc": np.empty((_CHUNK, n + 1, m, k), c64),
                "yy": np.empty((n, k), c64), "rest": np.empty((n, k), np.float32),
                "total": np.empty(k, np.float32), "nrm": np.empty(k, np.float32),
                # constants of the step for n sources (float32, as the arrays they scale)
                "geo": np.float32(2 / self.m * min(self.mu, 0.5 / n)),
                "shrink": np.float32(1 - self.regularization * self.mu)}
        return b

    def adapt(self, w: np.ndarray, a: np.ndarray, x: np.ndarray, power: np.ndarray | None = None) -> np.ndarray:
        """Separate one frame and take one gradient step (eqs 35-42).

        Parameters
        ----------
        w : numpy.ndarray
            ``(S', M, K)`` complex64 rows of the active slots; updated in place.
        a : numpy.ndarray
            ``(S', M, K)`` steering vectors of those slots.
        x : numpy.ndarray
            ``(M, K)`` complex64 microphone spectra.
        power : numpy.ndarray, optional
            ``(K,)`` microphone power ``||X||^2 / M`` that normalises the decorrelation step
            (default: this frame's).

        Returns
        -------
        numpy.ndarray
            ``(S', K)`` complex64 separated spectra ``Y = W X`` (before the step).
        """
        n = a.shape[0]
        v = np.concatenate([np.asarray(x, np.complex64)[None], a]).astype(np.complex64)
        vc = np.conj(v)
        if power is None:
            power = (v[0] * vc[0]).real.sum(axis=0) * np.float32(1 / self.m)
        y = np.empty((n, self.k), np.complex64)
        self._adapt(w, v, vc, power, y)
        return y

    def _adapt(self, w: np.ndarray, v: np.ndarray, vc: np.ndarray, power: np.ndarray, y: np.ndarray) -> None:
        """:meth:`adapt` on ``v = [X; A]`` ``(S'+1, M, K)`` and its conjugate; ``y`` ``(S', K)`` gets ``W X``.

        In C (``_gss.c``) where it gives this numpy code's bits (:func:`compiled_form`), else :meth:`_adapt_numpy`.
        """
        form = compiled_form()
        if form is not None and _contiguous64(w, v, vc, y) and power.dtype == np.float32 and power.flags.c_contiguous:
            b = self._buffers(w.shape[0])
            native.check(native.library().flowears_gss_adapt(
                _addr(w), _addr(v), _addr(vc), _addr(power), _addr(y), w.shape[0], self.m,
                self.k, 4 / self.m * self.j1_weight * self.mu, b["geo"], b["shrink"], _NORM_FLOOR, form))
            return
        self._adapt_numpy(w, v, vc, power, y)

    def _adapt_numpy(self, w: np.ndarray, v: np.ndarray, vc: np.ndarray, power: np.ndarray, y: np.ndarray) -> None:
        """:meth:`_adapt` in numpy.

        The products with ``X`` and with each steering vector are one broadcast product, and the
        update's terms are subtracted in one reduction, in the order of eq 39 term by term.
        """
        m, n = self.m, w.shape[0]
        b = self._buffers(n)
        wv, prod, terms = b["wv"], b["prod"], b["terms"]
        for s in range(n):   # one source at a time: the work arrays stay small (in the CPU cache)
            np.sum(np.multiply(w[s], v, out=prod), axis=1, out=wv[s])  # [W X | W A]
        y[...] = wv[:, 0]                                               # eq 35, (S', K)
        yy = np.multiply(y, np.conjugate(y, out=b["yy"]), out=b["yy"])
        p = yy.real                                                     # |Y|^2, (S', K)
        total = np.sum(p, axis=0, out=b["total"])
        # Eq 39 divides by ||Rxx||^2 = ||X||^4. In the normalised coordinates that is (||X||^2/M)^2; using
        # max(||X||^2/M, sum |Y|^2) instead is the same while the outputs carry no more power than a
        # microphone, and bounds the relative step by 4 mu j1_weight when they carry more (no divergence).
        nrm = np.maximum(np.maximum(power, total, out=b["nrm"]), _NORM_FLOOR, out=b["nrm"]).astype(np.float64)
        nrm *= nrm
        scale = np.divide(4 / m * self.j1_weight * self.mu, nrm, out=nrm)   # float64: no underflow
        coef = b["coef"]
        # Decorrelation (eqs 36, 40-42): (Ryy - diag Ryy) Y = Y * (sum of the other |Y_r|^2).
        rest = np.subtract(total, p, out=b["rest"])
        rest *= scale.astype(np.float32)
        np.multiply(y, rest, out=coef[:, 0])
        # Geometric constraint (eq 37): (W A - I) A^H, normalised by M; computed before W changes.
        wv.reshape(n * (n + 1), self.k)[1:: n + 2] -= 1                 # (W A)[s, s] - 1
        # The geometric step contracts W A - I by (1 - 2 mu eig(A^H A)/M) and eig <= S': bounded for stability.
        np.multiply(wv[:, 1:], b["geo"], out=coef[:, 1:])
        # Update (eq 39): W <- (1 - lambda mu) W - mu (grad J1 + grad J2).
        for s in range(n):
            np.multiply(w[s], b["shrink"], out=terms[0])
            np.multiply(coef[s, :, None, :], vc, out=terms[1:])
            np.subtract.reduce(terms, axis=0, out=w[s])

    # ------------------------------------------------------------------- frames
    def _steps_compiled(self, w: np.ndarray, v: np.ndarray, fresh: np.ndarray | None, b: dict, form: int
                        ) -> np.ndarray:
        """The frames ``v`` ``(L, S'+1, M, K)`` of one run in C (``_gss.c``: power, step, real DC and Nyquist);
        ``fresh``: the rows that start from the geometry at the first frame (None: not the run's first chunk).
        The separated ``(L, S', K)``."""
        lib = native.library()
        frames, n = v.shape[0], w.shape[0]
        y = np.empty((frames, n, self.k), np.complex64)
        ns = self.norm_smoothing
        for i in range(frames):
            if i == 0 and fresh is not None and fresh.any():
                w[fresh] = self.initial_rows(v[0, 1:])[fresh]
            first = self.power is None
            if first:
                self.power = np.empty(self.k, np.float32)
            native.check(lib.flowears_gss_step(
                _addr(w), _addr(v[i]), _addr(self.power), _addr(y[i]), n, self.m, self.k,
                4 / self.m * self.j1_weight * self.mu, b["geo"], b["shrink"], _NORM_FLOOR, ns, 1 - ns,
                np.float32(1 / self.m), int(first), int(self.nyquist), form))
        return y

    def _follow_power(self, nx: np.ndarray) -> None:
        """Running microphone power from this frame's ``||X||^2 / M`` ``nx`` ``(K,)``.

        It weighs loud frames more than quiet ones (noise, reverberation tails), as a covariance over
        time would; it runs whether or not sources are tracked.
        """
        if self.power is None:
            self.power = nx.copy()
        else:   # the floor also keeps it from turning subnormal
            self.power *= self.norm_smoothing
            self.power += (1 - self.norm_smoothing) * nx
            np.maximum(self.power, _NORM_FLOOR, out=self.power)

    def step(self, x: np.ndarray, tracks: np.ndarray) -> np.ndarray:
        """One frame: follow the track slots, separate, adapt.

        Parameters
        ----------
        x : numpy.ndarray
            ``(M, K)`` complex64 microphone spectra.
        tracks : numpy.ndarray
            ``(S, 5)`` tracks: id, x, y, z, activity.

        Returns
        -------
        numpy.ndarray
            ``(S, K)`` complex64 separated spectra in slot order; zeros for empty slots.
        """
        return self.process(x[None], tracks[None])[0]

    def process(self, spectra: np.ndarray, tracks: np.ndarray) -> np.ndarray:
        """Frames ``(T, M, K)`` with tracks ``(T, S, 5)``: separated ``(T, S, K)`` complex64.

        Frame by frame as :meth:`step` would; within a run of frames with the same slot ids the
        active rows stay gathered, and the steering vectors, conjugates and microphone powers of a
        few frames are computed at once (a track moves every frame).
        """
        t_total = spectra.shape[0]
        out = np.zeros((t_total, self.s, self.k), np.complex64)
        x = np.asarray(spectra, np.complex64)
        ids = np.rint(tracks[:, :, 0]).astype(np.int64)
        inv_m = np.float32(1 / self.m)
        form = compiled_form()
        for t0, t1 in slot_runs(ids):
            new, active = slot_changes(ids[t0], self.ids)
            if np.any(ids[t0] != self.ids):
                self.w[~active] = 0
            self.ids = ids[t0]
            act = np.flatnonzero(active)
            if act.size == 0:
                nx = (x[t0:t1] * np.conj(x[t0:t1])).real.sum(axis=1) * inv_m
                for t in range(t1 - t0):
                    self._follow_power(nx[t])
                continue
            n, fresh = act.size, new[act]
            w = self.w[act]
            b = self._buffers(n)
            for c0 in range(t0, t1, _CHUNK):
                c1 = min(c0 + _CHUNK, t1)
                v, vc = b["v"][: c1 - c0], b["vc"][: c1 - c0]          # [X; A] per frame and conj
                v[:, 0] = x[c0:c1]
                self.steering.vectors(tracks[c0:c1, act, 1:4].reshape(-1, 3), out=v[:, 1:])
                if form is not None and w.flags.c_contiguous:
                    out[c0:c1, act] = self._steps_compiled(w, v, fresh if c0 == t0 else None, b, form)
                    continue
                np.conjugate(v, out=vc)
                nx = (x[c0:c1] * vc[:, 0]).real.sum(axis=1) * inv_m
                y = np.empty((c1 - c0, n, self.k), np.complex64)
                for i in range(c1 - c0):
                    self._follow_power(nx[i])
                    if c0 + i == t0 and fresh.any():
                        w[fresh] = self.initial_rows(v[0, 1:])[fresh]
                    self._adapt(w, v[i], vc[i], self.power, y[i])
                y[:, :, 0] = y[:, :, 0].real                           # DC and Nyquist are real
                if self.nyquist:
                    y[:, :, -1] = y[:, :, -1].real
                out[c0:c1, act] = y
            self.w[act] = w
        return out


def _contiguous64(*arrays: np.ndarray) -> bool:
    return all(a.dtype == np.complex64 and a.flags.c_contiguous for a in arrays)


@lru_cache(maxsize=1)
def compiled_form() -> int | None:
    """Which complex product of ``_gss.c`` gives :meth:`GeometricSourceSeparation._adapt_numpy`'s bits here.

    numpy's complex64 product rounds ``ar br - ai bi`` once or twice depending on the processor its vector
    loops run on (fused multiply-adds or not): the kernel has both forms, and this runs each on a small
    random frame beside the numpy step (about a millisecond, once a process).  1: fused, 0: plain, None: the
    library is not built or switched off (``FLOWEARS_NATIVE=0``), or neither form matches: numpy runs.
    """
    lib = native.library()
    if lib is None:
        return None
    n, m, k = 2, 3, 19
    gss = object.__new__(GeometricSourceSeparation)
    gss.s, gss.m, gss.k, gss.mu, gss.j1_weight, gss.regularization, gss._work = n, m, k, 0.05, 1.0, 0.25, {}
    drawn = [0]

    def uniform(*shape: int) -> np.ndarray:
        # irregular values in [0, 1) without numpy.random (whose import costs a run's start-up 8 ms)
        count = int(np.prod(shape))
        i = np.arange(drawn[0], drawn[0] + count, dtype=np.float64)
        drawn[0] += count
        return (np.sin(i * 12.9898 + 1.0) * 43758.5453 % 1.0).reshape(shape)

    def c64(*shape: int) -> np.ndarray:
        return ((2 * uniform(*shape) - 1) + 1j * (2 * uniform(*shape) - 1)).astype(np.complex64)

    w, v = c64(n, m, k), c64(n + 1, m, k)
    v[0, :, :2] = 0
    vc = np.conj(v)
    power = uniform(k).astype(np.float32)
    power[:3] = 0
    w_ref, y_ref = w.copy(), np.empty((n, k), np.complex64)
    gss._adapt_numpy(w_ref, v, vc, power, y_ref)
    b = gss._buffers(n)
    for form in ((1, 0) if lib.flowears_gss_fused_available() else (0,)):
        w_c, y_c = w.copy(), np.empty((n, k), np.complex64)
        native.check(lib.flowears_gss_adapt(_addr(w_c), _addr(v), _addr(vc), _addr(power),
                                            _addr(y_c), n, m, k, 4 / m * gss.j1_weight * gss.mu, b["geo"],
                                            b["shrink"], _NORM_FLOOR, form))
        if w_c.tobytes() != w_ref.tobytes() or y_c.tobytes() != y_ref.tobytes():
            continue
        # and the whole frame of _steps_compiled: the microphones' power (a first frame) and the step
        nx = (v[0] * vc[0]).real.sum(axis=0) * np.float32(1 / m)
        w_ref, y_ref = w.copy(), np.empty((n, k), np.complex64)
        gss._adapt_numpy(w_ref, v, vc, nx, y_ref)
        y_ref[:, 0], y_ref[:, -1] = y_ref[:, 0].real, y_ref[:, -1].real
        w_c, y_c, p_c = w.copy(), np.empty((n, k), np.complex64), np.empty(k, np.float32)
        native.check(lib.flowears_gss_step(_addr(w_c), _addr(v), _addr(p_c), _addr(y_c), n, m, k,
                                           4 / m * gss.j1_weight * gss.mu, b["geo"], b["shrink"], _NORM_FLOOR,
                                           np.float32(0.99), np.float32(1) - np.float32(0.99), np.float32(1 / m), 1, 1,
                                           form))
        if p_c.tobytes() == nx.tobytes() and w_c.tobytes() == w_ref.tobytes() and y_c.tobytes() == y_ref.tobytes():
            return form
    return None


class Gss(Separator):
    """Geometric source separation of the tracked sources (ManyEars section 2.4, eqs 35-42).

    One unmixing matrix per frequency bin, initialised from the tracked directions
    and the array geometry, adapted every frame by a normalised gradient
    step on decorrelation and geometric costs. A slot whose id changes starts again
    from the geometry; empty slots output zeros. Output rows follow the slot order of
    the tracks.
    """

    cost = 3.7  # relative CPU per frame (flowears.stages): two sources; grows with the square of their number


    mu = Param(float, default=0.05, gt=0, le=0.2, tunable=True,
               doc="normalised adaptation step per frame: the geometric error of well separated sources "
                   "shrinks by (1 - 2 mu) a frame (paper's mu=0.001 on its cube = 0.008)")
    j1_weight = Param(float, default=1.0, ge=0, le=20, tunable=True,
                      doc="weight of the decorrelation (J1) gradient relative to the geometric (J2) one "
                          "(paper on its cube: 1/64); the decorrelation step is 4 mu j1_weight <= 1.5 relative")
    regularization = Param(float, default=0.25, ge=0, le=10,
                           doc="shrinkage lambda bounding the white-noise gain; the geometric solution is "
                               "(A^H A/M + lambda/2 I)^-1 A^H/M (paper's lambda=0.5 on its cube = 0.0625)")
    norm_smoothing = Param(float, default=0.99, ge=0, lt=1,
                           doc="per-frame smoothing of the microphone power that normalises the decorrelation "
                               "step (0: each frame's own, as eq 39)")
    init = Param(str, default="pinv", choices=("pinv", "das"),
                 doc="a new source's unmixing row: regularised pseudo-inverse of A, or delay-and-sum")

    def check_params(self) -> list[tuple[str, str]]:
        if 4 * self.mu * self.j1_weight > 1.5:  # the relative decorrelation step 4 mu j1_weight diverges above 1.5
            return [("j1_weight", f"times mu must be at most 0.375, or the decorrelation step is unstable; "
                                  f"got {self.j1_weight:g} x {self.mu:g} = {self.mu * self.j1_weight:g}")]
        return []

    def start(self, ctx: RunContext) -> None:
        meta = ctx.meta
        steering = self.steering(ctx)
        self._gss = GeometricSourceSeparation(steering, ctx.sizes["S"], self.mu, self.j1_weight,
                                              self.regularization, self.init, meta.frame_length % 2 == 0,
                                              self.norm_smoothing)

    def retuned(self, changed: dict) -> None:
        # the step's constants are cached per source count: new ones from the next frame, the unmixing kept
        self._gss.mu, self._gss.j1_weight = self.mu, self.j1_weight
        self._gss._work.clear()

    def reset(self) -> None:
        self._gss.reset()

    def process(self, spectra: np.ndarray, tracks: np.ndarray) -> dict[str, np.ndarray]:
        return {"separated": self._gss.process(spectra, tracks)}
