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


def fold_to_listening_side(directions: np.ndarray, positions: np.ndarray | None) -> np.ndarray:
    """Directions as a planar array reports them: reflected to the side its plane's normal points to.

    Microphones in one plane hear a source and its mirror image through the plane alike, so the
    localizers report every direction on one side (``flowears.blocks.loc.planar``).  Scoring a planar
    array against the unfolded truth would count a talker 10 degrees below a horizontal board as 20 degrees
    off, an error no localizer on that board can avoid; scored against the folded truth, only what the
    array can resolve counts.  3-D arrays (and a truth without microphone positions) are left as they are.

    Parameters
    ----------
    directions : numpy.ndarray
        ``(..., 3)`` unit vectors in the array frame.
    positions : numpy.ndarray or None
        ``(M, 3)`` microphone positions, metres.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` a folded copy, or ``directions`` itself.
    """
    if positions is None or len(positions) < 3:
        return directions
    from flowears.blocks.loc.planar import planar_normal  # the localizers' own test and orientation

    normal = planar_normal(np.asarray(positions, float))
    if normal is None:
        return directions
    d = np.array(directions, float)
    along = d @ normal
    behind = along < 0
    d[behind] -= 2 * along[behind, None] * normal
    return d
