"""Directions on the unit sphere: great-circle distances and azimuth/elevation in degrees."""

from __future__ import annotations

import numpy as np


def great_circle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors, degrees.

    Parameters
    ----------
    a, b : numpy.ndarray
        ``(..., 3)`` unit vectors (broadcast against each other).

    Returns
    -------
    numpy.ndarray
        ``(...)`` degrees in [0, 180]. Uses ``atan2(|a x b|, a . b)``, accurate for small angles too.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))


def azimuth_deg(xyz: np.ndarray) -> np.ndarray:
    """Azimuth (longitude) ``atan2(y, x)`` in degrees, (-180, 180]; ``xyz`` is ``(..., 3)``."""
    xyz = np.asarray(xyz, float)
    return np.degrees(np.arctan2(xyz[..., 1], xyz[..., 0]))


def elevation_deg(xyz: np.ndarray) -> np.ndarray:
    """Elevation (latitude) ``asin(z)`` in degrees, [-90, 90]; ``xyz`` is ``(..., 3)`` unit vectors."""
    xyz = np.asarray(xyz, float)
    return np.degrees(np.arcsin(np.clip(xyz[..., 2], -1.0, 1.0)))


def wrap_deg(angle: np.ndarray) -> np.ndarray:
    """Wrap degrees to [-180, 180)."""
    return (np.asarray(angle, float) + 180.0) % 360.0 - 180.0


def direction(azimuth: float | np.ndarray, elevation: float | np.ndarray) -> np.ndarray:
    """Unit vector(s) ``(..., 3)`` from azimuth and elevation in degrees (x forward, y left, z up)."""
    az = np.radians(np.asarray(azimuth, float))
    el = np.radians(np.asarray(elevation, float))
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def listening_side(positions: np.ndarray | None) -> np.ndarray | None:
    """The side a planar array reports directions on, as its plane's unit normal; ``None`` for a 3-D array.

    Microphones in one plane hear a source and its mirror image through the plane alike, so the
    localizers report every direction on one side (``flowears.blocks.loc.planar``).  Scoring a planar
    array against the unfolded truth would count a talker 10 degrees below a horizontal board as 20 degrees
    off, an error no localizer on that board can avoid; scored against the truth folded to this side (with
    ``flowears.blocks.loc.planar.fold_to_side``, as the localizers fold), only what the array can resolve
    counts.

    Parameters
    ----------
    positions : numpy.ndarray or None
        ``(M, 3)`` microphone positions, metres; ``None`` (a truth without them): no folding.

    Returns
    -------
    numpy.ndarray or None
        ``(3,)`` the normal, oriented as the localizers orient it.
    """
    if positions is None or len(positions) < 3:
        return None
    from flowears.blocks.loc.planar import planar_normal  # the localizers' own test and orientation

    return planar_normal(np.asarray(positions, float))
