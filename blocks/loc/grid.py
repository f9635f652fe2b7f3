"""Unit-sphere search grids: a subdivided icosahedron and the links of a coarse-to-fine search.

Level ``n`` has ``10 * 4**n + 2`` points (level 2: 162, level 4: 2562), spaced almost uniformly
(the nearest-neighbour distances of level 4 stay within about +-15 % of their mean).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True, eq=False)
class SphereGrid:
    """Points of a subdivided icosahedron and their neighbours.

    Attributes
    ----------
    points : numpy.ndarray
        ``(G, 3)`` float64 unit vectors.
    neighbours : numpy.ndarray
        ``(G, 6)`` int indices of each point's neighbours along the mesh edges (the 12 points of
        degree 5 repeat their first neighbour in the last column).
    level : int
        Number of subdivisions.
    spacing : float
        Mean angle between neighbouring points, radians.
    """

    points: np.ndarray
    neighbours: np.ndarray
    level: int
    spacing: float

    @property
    def size(self) -> int:
        return int(self.points.shape[0])


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
                  [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


def _unique_rows(pairs: np.ndarray, n: int,
                 inverse: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """``np.unique(pairs, axis=0)`` (and its inverse) for ``(E, 2)`` indices below ``n``, sorted the same way.

    As one integer key per row: several times quicker than numpy's row-wise unique, the grid being built at
    every run's start.
    """
    keys, inv = np.unique(pairs[:, 0] * n + pairs[:, 1], return_inverse=True)
    rows = np.stack([keys // n, keys % n], axis=1)
    return (rows, inv.reshape(-1)) if inverse else rows


def _sorted_unique(x: np.ndarray) -> np.ndarray:
    """``np.unique`` of a 1-D integer array, without numpy's check for masked arrays (which imports numpy.ma)."""
    x = np.sort(x)
    return x[np.concatenate([[True], x[1:] != x[:-1]])] if x.size else x


def _subdivide(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle in four; the new points are edge midpoints pushed onto the sphere."""
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges.sort(axis=1)
    uniq, inverse = _unique_rows(edges, v.shape[0], inverse=True)
    mid = v[uniq[:, 0]] + v[uniq[:, 1]]
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    n_f = f.shape[0]
    m = inverse.reshape(3, n_f) + v.shape[0]          # midpoint ids of edges 01, 12, 20
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    ab, bc, ca = m[0], m[1], m[2]
    faces = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                            np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    return np.concatenate([v, mid]), faces


@lru_cache(maxsize=8)
def icosphere(level: int = 4) -> SphereGrid:
    """The unit-sphere grid of a subdivided icosahedron.

    Parameters
    ----------
    level : int
        Subdivisions, 0 to 7 (4 gives the paper's 2562 points).

    Returns
    -------
    SphereGrid
        Cached; treat its arrays as read-only.
    """
    if not 0 <= level <= 7:
        raise ValueError(f"icosphere level must be 0..7, got {level}")
    v, f = _icosahedron()
    for _ in range(level):
        v, f = _subdivide(v, f)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges = _unique_rows(np.sort(edges, axis=1), v.shape[0])
    both = np.concatenate([edges, edges[:, ::-1]])
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    counts = np.bincount(both[:, 0], minlength=v.shape[0])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    nb = np.empty((v.shape[0], 6), dtype=np.int64)
    for j in range(6):
        col = np.minimum(j, counts - 1)
        nb[:, j] = both[starts + col, 1]
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", v[edges[:, 0]], v[edges[:, 1]]), -1, 1))
    for arr in (v, nb):
        arr.setflags(write=False)
    return SphereGrid(v, nb, level, float(ang.mean()))


@dataclass(frozen=True, eq=False)
class Hierarchy:
    """Links between a coarse and a fine grid for a two-stage search.

    Attributes
    ----------
    coarse, fine : SphereGrid
    parent : numpy.ndarray
        ``(G_fine,)`` index of the nearest coarse point of each fine point.
    members : numpy.ndarray
        ``(G_coarse, C)`` the fine points whose nearest coarse point it is (its cell), padded by
        repeating the first.
    cover : numpy.ndarray
        ``(G_coarse, C2)`` the fine points around which a coarse point's bound must hold so that it bounds
        every direction of its cell: the cell and the ring of fine neighbours around it (padded alike).
    """

    coarse: SphereGrid
    fine: SphereGrid
    parent: np.ndarray
    members: np.ndarray
    cover: np.ndarray


def _padded(groups: list[np.ndarray]) -> np.ndarray:
    width = max(len(g) for g in groups)
    out = np.empty((len(groups), width), dtype=np.int64)
    for i, g in enumerate(groups):
        out[i, :len(g)] = g
        out[i, len(g):] = g[0]
    return out


@lru_cache(maxsize=8)
def hierarchy(fine_level: int = 4, coarse_level: int = 2) -> Hierarchy:
    """Link the points of a fine icosphere to those of a coarser one (ODAS's 162 -> 2562 search).

    Parameters
    ----------
    fine_level, coarse_level : int
        Subdivisions of each grid, ``coarse_level <= fine_level``.
    """
    if coarse_level > fine_level:
        raise ValueError("the coarse level must not be finer than the fine level")
    coarse, fine = icosphere(coarse_level), icosphere(fine_level)
    parent = np.argmax(dot3(fine.points, coarse.points), axis=1)
    members, cover = [], []
    for c in range(coarse.size):
        own = np.flatnonzero(parent == c)
        members.append(own)
        cover.append(_sorted_unique(np.concatenate([own, fine.neighbours[own].ravel()])))
    return Hierarchy(coarse, fine, parent, _padded(members), _padded(cover))


def dot3(u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``u @ d.T`` for ``u`` ``(..., 3)`` and ``d`` ``(n, 3)``, as explicit products and sums.

    BLAS may round a small product differently depending on how many rows it has, which would make
    results depend on the batch size; this does not.
    """
    return u[..., 0, None] * d[:, 0] + u[..., 1, None] * d[:, 1] + u[..., 2, None] * d[:, 2]


# tangent-plane offsets of the quadratic fit: a 3 x 3 stencil (central differences, including the mixed one)
STENCIL = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], float)


def refine_on_sphere(evaluate: Callable[[np.ndarray], np.ndarray], u: np.ndarray, h: float,
                     steps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Climb to a nearby maximum of a smooth function on the sphere, off any grid.

    Each step evaluates a 3 x 3 stencil of spacing ``h`` on the tangent plane around the current point,
    fits a quadratic (central differences) and moves to its maximum, or to the best stencil point where
    the fit is not concave or its maximum is out of reach; ``h`` halves at every step.

    Parameters
    ----------
    evaluate : callable
        ``f(points)`` with ``points`` ``(T, n, 3)`` unit vectors, returning ``(T, n)`` values.
    u : numpy.ndarray
        ``(T, 3)`` starting points (unit vectors).
    h : float
        First stencil spacing, radians.
    steps : int
        Newton steps.

    Returns
    -------
    u : numpy.ndarray
        ``(T, 3)`` the best point visited.
    value : numpy.ndarray
        ``(T,)`` float32, the function there.
    """
    t = u.shape[0]
    rows = np.arange(t)
    offs = STENCIL
    best_u = u.copy()
    best_e = np.full(t, -np.inf)
    for _ in range(steps):
        e1, e2 = tangent_basis(u)
        pts = u[:, None, :] + h * (offs[None, :, 0, None] * e1[:, None, :] + offs[None, :, 1, None] * e2[:, None, :])
        pts /= np.sqrt(np.sum(pts * pts, axis=-1, keepdims=True))
        f = np.asarray(evaluate(pts), dtype=np.float64)                  # (T, 9)
        k = np.argmax(f, axis=1)
        fk = f[rows, k]
        better = fk > best_e
        best_e = np.where(better, fk, best_e)
        best_u[better] = pts[rows, k][better]
        g1 = (f[:, 1] - f[:, 2]) / (2 * h)
        g2 = (f[:, 3] - f[:, 4]) / (2 * h)
        h11 = (f[:, 1] - 2 * f[:, 0] + f[:, 2]) / h ** 2
        h22 = (f[:, 3] - 2 * f[:, 0] + f[:, 4]) / h ** 2
        h12 = (f[:, 5] - f[:, 6] - f[:, 7] + f[:, 8]) / (4 * h ** 2)
        det = h11 * h22 - h12 ** 2
        concave = (h11 < 0) & (det > 0)
        safe = np.where(concave, det, 1.0)
        d1 = -(h22 * g1 - h12 * g2) / safe
        d2 = -(h11 * g2 - h12 * g1) / safe
        far = (~concave) | (np.hypot(d1, d2) > 1.5 * h)
        d1 = np.where(far, h * offs[k, 0], d1)
        d2 = np.where(far, h * offs[k, 1], d2)
        u = u + d1[:, None] * e1 + d2[:, None] * e2
        u /= np.sqrt(np.sum(u * u, axis=-1, keepdims=True))
        h /= 2
    e = np.asarray(evaluate(u[:, None, :]), dtype=np.float64)[:, 0]
    better = e >= best_e
    best_u[better] = u[better]
    return best_u, np.where(better, e, best_e).astype(np.float32)


def tangent_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to each other and to ``u`` (``(..., 3)``), smooth except at +-x."""
    x, y, z = u[..., 0], u[..., 1], u[..., 2]
    near_x = np.abs(x) > 0.9
    # e1 = u x ref with ref = (1, 0, 0), or (0, 1, 0) near +-x (written in place: a Newton step calls this
    # on a few dozen points, where the cost is the number of numpy calls)
    e1 = np.empty(np.shape(u))
    e1[..., 0] = np.where(near_x, -z, 0.0)
    e1[..., 1] = np.where(near_x, 0.0, z)
    e1[..., 2] = np.where(near_x, x, -y)
    e1 /= np.sqrt(np.add.reduce(e1 * e1, axis=-1, keepdims=True))
    a, b, c = e1[..., 0], e1[..., 1], e1[..., 2]
    e2 = np.empty_like(e1)                                                      # u x e1
    np.subtract(y * c, z * b, out=e2[..., 0])
    np.subtract(z * a, x * c, out=e2[..., 1])
    np.subtract(x * b, y * a, out=e2[..., 2])
    return e1, e2


__all__ = ["SphereGrid", "Hierarchy", "icosphere", "hierarchy", "tangent_basis", "dot3", "refine_on_sphere"]
