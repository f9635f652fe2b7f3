"""Subspaces of the MUSIC family: spatial correlations, the noise correlation, SEVD / GEVD / GSVD bases.

Per bin k of a subset of the band and per frame, with ``y = zeta X / |X|`` the weighted, whitened snapshot
(eq 5 of the ManyEars paper, as :func:`srp_phat.weighted_phat`):

- ``R = a R' + (1 - a) y y^H`` (:class:`Correlations`), the spatial correlation matrix;
- ``K``, the noise correlation (:class:`NoiseCorrelation`): ``n = X / |X|`` averaged over the frames and
  bins whose SNR weights say "noise only", starting from the identity (spatially white noise).

The three methods (Nakamura, Nakadai & Ince, "Real-time super-resolution sound source localization for
robots", IROS 2012; HARK's LocalizeMUSIC, ``MUSIC_ALGORITHM`` = SEVD, GEVD, GSVD) differ in the basis
whose leading vectors span the signal subspace (:func:`bases`, :func:`noise_transform`):

- SEVD: ``R = E Lambda E^H``; ``W = I``.
- GEVD: ``R e = lambda K e``.  With ``K = L L^H`` (Cholesky) this is the eigenproblem of the whitened
  ``L^-1 R L^-H`` (orthonormal ``E``); a steering vector is whitened alike, ``W = L^-1``.  The generalized
  eigenvectors ``L^-H E`` of the noise subspace are orthogonal to the sources' steering vectors, whatever
  the noise's spatial colour.
- GSVD: ``K^-1 R = E_l Sigma E_r^H``, the left singular vectors (orthonormal, unlike the eigenvectors of the
  non-Hermitian ``K^-1 R``); ``W = I``.  They are computed here as the eigenvectors of ``(K^-1 R)(K^-1 R)^H``,
  whose eigenvalues are ``Sigma^2``: the same vectors, at the price of one Hermitian eigendecomposition.

What a search maximizes is the signal-subspace energy of the (whitened) steering vectors summed over the bins,
``sum_k |E_s^H W a_k(u)|^2 = sum_k a^H F_k a`` with ``F = G G^H`` and ``G = W^H E_s`` (:func:`factor`,
:func:`form_pairs`). A steering vector has ``|a_m| = 1``, so the diagonal of ``F`` is the same for every
direction and only its pairs count: ``2 sum_{i<j} Re(F_ij e^{j w (t_j - t_i)})``, the steered response of
SRP-PHAT with ``F`` in place of the cross-spectra. That is why the MUSIC block searches with SrpPhat's
correlations, branch and bound and Newton refinement. With ``W = I`` (SEVD, GSVD) the ranking is exactly
MUSIC's pseudo-spectrum ``1 / mean_k (1 - |E_s^H a_k|^2 / M)``. With GEVD, MUSIC's noise-subspace cost
``|(I - P) W a|^2`` (HARK's denominator) would shrink at the noise's own direction, where whitening shortens ``W a``,
and make a fan the peak of every frame without speech; the signal-subspace energy does the reverse.

All complex products are matrix products of one shape per matrix (numpy calls BLAS once per matrix) or real
arithmetic, so results do not depend on the number of frames per call.
"""

from __future__ import annotations

import numpy as np

METHODS = ("sevd", "gevd", "gsvd")
LOADING = 1e-2    # diagonal loading of the noise correlation, relative to its mean diagonal (1)


def outer_products(yr: np.ndarray, yi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``y y^H`` per frame and bin from real and imaginary parts ``(M, T, Kb)``: two ``(T, Kb, M, M)`` float32."""
    ar, ai = yr.transpose(1, 2, 0), yi.transpose(1, 2, 0)                 # (T, Kb, M)
    re = ar[..., :, None] * ar[..., None, :]
    re += ai[..., :, None] * ai[..., None, :]
    im = ai[..., :, None] * ar[..., None, :]
    im -= ar[..., :, None] * ai[..., None, :]
    return re, im


class Correlations:
    """Recursive average of spatial correlation matrices over frames, ``R = a R' + (1 - a) S`` per bin.

    With ``rate`` (``(T, Kb)``) per frame and bin, the update is ``R = R' + rate (S - R')`` instead; a rate of
    0 keeps the matrix.  Without ``rate`` the first frame of a stream replaces the zero state (no memory of
    it); the state is kept as float32 real and imaginary parts.

    Parameters
    ----------
    bins, mics : int
        Kb and M.
    alpha : float
        ``a`` in [0, 1).
    identity : bool
        Start from the identity (a noise correlation) rather than from zero.
    """

    def __init__(self, bins: int, mics: int, alpha: float, identity: bool = False) -> None:
        self.alpha, self.identity = float(alpha), identity
        self.shape = (2, bins, mics, mics)
        self.reset()

    def reset(self) -> None:
        self.state = np.zeros(self.shape, dtype=np.float32)
        if self.identity:
            self.state[0] = np.eye(self.shape[2], dtype=np.float32)
        self.frames = 0

    def process(self, re: np.ndarray, im: np.ndarray, rate: np.ndarray | None = None) -> np.ndarray:
        """Average the snapshots' ``(T, Kb, M, M)`` outer products; return every frame's matrices ``(T, Kb, M, M)``
        complex128."""
        t = re.shape[0]
        out = np.empty((t,) + self.shape, dtype=np.float32)                # (T, 2, Kb, M, M)
        prev = self.state
        diff = np.empty_like(prev)
        for i in range(t):      # the same float32 operations for every frame: batch-invariant
            cur = out[i]
            if rate is None:
                a = np.float32(self.alpha if self.frames + i else 0.0)
                np.multiply(prev, a, out=cur)
                cur[0] += re[i] * (np.float32(1) - a)
                cur[1] += im[i] * (np.float32(1) - a)
            else:
                g = rate[i][:, None, None]
                np.subtract(re[i], prev[0], out=diff[0])
                np.subtract(im[i], prev[1], out=diff[1])
                diff *= g
                np.add(prev, diff, out=cur)
            prev = cur
        self.frames += t
        if t:
            self.state = prev.copy()
        r = np.empty((t,) + self.shape[1:], dtype=np.complex128)
        r.real = out[:, 0]
        r.imag = out[:, 1]
        return r


class NoiseCorrelation:
    """The noise correlation matrix of every bin, from the frames and bins without speech.

    ``noise.Mcra`` gives each microphone's noise power but not the phases between microphones, which is what
    tells a directional noise (a fan, a motor) from the talkers; the SNR weights zeta of ``noise.SnrWeight``
    (computed from MCRA's estimate) say where the noise is alone.  A bin of a frame whose mean weight is
    below ``threshold`` updates ``K = b K' + (1 - b) n n^H`` with the unit-modulus snapshot ``n = X / |X|``;
    other bins keep their matrix.  ``K`` starts as the identity (spatially white noise, for which GEVD and
    GSVD are SEVD) and is normalised to a mean diagonal of 1 and loaded by ``LOADING`` before use.

    Parameters
    ----------
    bins, mics : int
        Kb and M.
    alpha : float
        ``b`` in [0, 1).
    threshold : float
        Mean weight below which a bin counts as noise only.
    """

    def __init__(self, bins: int, mics: int, alpha: float, threshold: float) -> None:
        self.threshold = float(threshold)
        self.rate = np.float32(1.0 - alpha)
        self.average = Correlations(bins, mics, alpha, identity=True)

    def reset(self) -> None:
        self.average.reset()

    def process(self, re: np.ndarray, im: np.ndarray, weight: np.ndarray | None) -> np.ndarray:
        """``(T, Kb, M, M)`` complex128 normalised noise correlations after each frame.

        ``re``, ``im``: the outer products ``n n^H`` of the unit-modulus snapshots ``(T, Kb, M, M)``; ``weight``:
        the mean SNR weight of each frame and bin ``(T, Kb)``, or ``None`` (no evidence of noise: ``K`` stays
        the identity).
        """
        t, kb, m = re.shape[:3]
        if weight is None:
            rate = np.zeros((t, kb), dtype=np.float32)
        else:
            rate = np.where(weight < np.float32(self.threshold), self.rate, np.float32(0))
        k = self.average.process(re, im, rate)
        diag = np.real(np.trace(k, axis1=2, axis2=3)) / m
        k = scale(k, 1.0 / np.maximum(diag, 1e-12)[..., None, None])
        k += LOADING * np.eye(m)
        return k


def noise_transform(k: np.ndarray, method: str) -> np.ndarray:
    """What a method needs of the noise correlations ``K`` (``(..., M, M)``): ``L^-1`` with ``K = L L^H``
    (GEVD), or ``K^-1`` (GSVD)."""
    return np.linalg.inv(np.linalg.cholesky(k)) if method == "gevd" else np.linalg.inv(k)


def bases(r: np.ndarray, noise: np.ndarray | None, method: str) -> tuple[np.ndarray, np.ndarray]:
    """The orthonormal basis of each bin, strongest component first.

    Parameters
    ----------
    r : numpy.ndarray
        ``(T, Kb, M, M)`` spatial correlations.
    noise : numpy.ndarray or None
        ``(T, Kb, M, M)``: :func:`noise_transform` of the noise correlations (GEVD, GSVD).
    method : {"sevd", "gevd", "gsvd"}

    Returns
    -------
    e : numpy.ndarray
        ``(T, Kb, M, M)``: columns in decreasing order of eigenvalue (singular value).  For GEVD, the basis of
        the whitened problem: steering vectors are whitened by ``W = L^-1`` (:func:`factor`).
    strongest : numpy.ndarray
        ``(T, Kb)`` the largest eigenvalue (GSVD: singular value) of each bin.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "sevd":
        target = r
    elif method == "gevd":
        target = noise @ r @ _herm(noise)                                 # L^-1 R L^-H
    else:
        a = noise @ r                                                     # K^-1 R
        target = a @ _herm(a)
    lam, e = np.linalg.eigh(target)
    top = np.maximum(lam[..., -1], 0.0)
    return e[..., ::-1], np.sqrt(top) if method == "gsvd" else top


def factor(e: np.ndarray, w: np.ndarray | None, weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``G = W^H E`` as real and imaginary parts ``(D, M, T, Kb)`` float32, from ``e`` ``(T, Kb, M, D)``.

    ``|E^H W a|^2 = |G^H a|^2``: the (whitened) steering vector's energy in the subspace of ``E``.  Laid out
    vector-major and frame-minor, as the pair cross-spectra of :func:`srp_phat.cross_spectra`.
    """
    g = e if w is None else _herm(w) @ e
    if weight is not None:
        g = scale(g, np.sqrt(weight)[..., None, None])
    g = g.transpose(3, 2, 0, 1)
    return np.ascontiguousarray(g.real, dtype=np.float32), np.ascontiguousarray(g.imag, dtype=np.float32)


def form_pairs(gr: np.ndarray, gi: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pairs ``(i < j)`` of ``F = G G^H``, ``F_ij = sum_d G_id conj(G_jd)``: real and imaginary parts
    ``(P, T, Kb)``, the cross-spectra :func:`srp_phat.correlations` takes.  ``a^H F a = |G^H a|^2``."""
    ar, ai = gr[:, pairs[:, 0]], gi[:, pairs[:, 0]]                       # (D, P, T, Kb)
    br, bi = gr[:, pairs[:, 1]], gi[:, pairs[:, 1]]
    re = ar * br
    re += ai * bi
    im = ai * br
    im -= ar * bi
    return re.sum(axis=0), im.sum(axis=0)


def deflate(gr: np.ndarray, gi: np.ndarray, ar: np.ndarray, ai: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The subspace of ``G`` without the direction of the steering vectors ``a`` (``(M, T, Kb)`` real and
    imaginary parts).

    With ``c = G^H a`` (``= E^H W a``), ``E (I - c c^H / |c|^2)`` spans the rest of the subspace: one dimension
    less, the found source's share gone (a source found is removed before the next search, as in RAP-MUSIC,
    Mosher & Leahy 1999).  Its factor is ``G' = G - (G c) c^H / |c|^2``.  Bins where ``c`` vanishes keep their
    subspace.  Real arithmetic throughout (numpy's complex loops round differently in their vector and tail
    parts, which would make results depend on the batch size).
    """
    cr = (gr * ar).sum(axis=1)
    cr += (gi * ai).sum(axis=1)                                           # (D, T, Kb)
    ci = (gr * ai).sum(axis=1)
    ci -= (gi * ar).sum(axis=1)
    norm = (cr * cr + ci * ci).sum(axis=0)                                # (T, Kb)
    inv = np.where(norm > np.float32(1e-12), np.float32(1) / np.maximum(norm, np.float32(1e-12)), np.float32(0))
    hr = (gr * cr[:, None]).sum(axis=0)
    hr -= (gi * ci[:, None]).sum(axis=0)                                  # G c: (M, T, Kb)
    hi = (gr * ci[:, None]).sum(axis=0)
    hi += (gi * cr[:, None]).sum(axis=0)
    cr *= inv
    ci *= inv
    nr = gr - (hr * cr[:, None] + hi * ci[:, None])                       # G - (G c) c^H / |c|^2
    ni = gi - (hi * cr[:, None] - hr * ci[:, None])
    return nr, ni


def scale(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Complex ``c`` times real ``s`` (broadcast), as real products: numpy's complex loops round differently
    in their vector and tail parts, which would make results depend on the batch size."""
    c = np.ascontiguousarray(c, dtype=np.complex128)
    out = c.view(np.float64).reshape(c.shape + (2,)) * np.asarray(s, dtype=np.float64)[..., None]
    return out.view(np.complex128).reshape(np.broadcast_shapes(c.shape, np.shape(s)))


def _herm(a: np.ndarray) -> np.ndarray:
    return np.conj(np.swapaxes(a, -1, -2))


__all__ = ["METHODS", "Correlations", "NoiseCorrelation", "outer_products", "noise_transform", "bases", "factor",
           "form_pairs", "deflate", "scale"]
