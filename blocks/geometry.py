"""The one propagation model of the library: how far sound travels from a direction to each microphone.

Localizers (``loc.*``) and separators (``sep.*``) steer with the same model and the same reference point,
so that a direction found by one means the same to the other: the **centroid of the microphones**
(also the reference of the simulator's ground truth, :mod:`flowears.sim.truth`).  A source in unit
direction ``u`` is either far (a plane wave: the path to microphone ``m`` differs from the centroid's by
``-u . (p_m - c)``) or a point at ``distance`` metres from the centroid (a spherical wave: the path is
``|c + distance u - p_m|``).  The tracks carry no distance, so it is a nominal one for the whole array;
the phases only are modelled (no 1/r amplitude).
"""

from __future__ import annotations

import numpy as np

from flowears.arrays import MicArray
from flowears.block import ParamProblems
from flowears.groups import Group
from flowears.params import Param


class NearField(Group):
    """Propagation model: plane waves, or point sources at a nominal distance from the microphones' centroid."""

    source_distance = Param(float, default=None, gt=0, nullable=True, unit="m",
                            doc="distance of the modelled point sources from the microphones' centroid; "
                                "null: plane waves (far field)")

    def check_array(self, arr: MicArray) -> str | None:
        """Why this model cannot steer ``arr`` (its sources would be inside the array), or None."""
        if self.source_distance is None:
            return None
        reach = float(np.linalg.norm(arr.positions - centroid(arr.positions), axis=1).max())
        if self.source_distance <= reach:
            return (f"{self.source_distance:g} m puts the sources inside the array {arr.name} (its microphones "
                    f"reach {reach:.2f} m from their centroid); give the talkers' distance, or null for plane "
                    f"waves")
        return None


def near_field_problems(near_field: NearField, arr: MicArray) -> None:
    """Raise :class:`~flowears.block.ParamProblems` at ``source_distance`` when ``near_field`` puts the
    sources inside ``arr`` (``derive`` of every localizer and separator: ``flowears check`` reports it)."""
    why = near_field.check_array(arr)
    if why is not None:
        raise ParamProblems([("source_distance", why)])


def centroid(positions: np.ndarray) -> np.ndarray:
    """The reference point ``(3,)`` of every steering model: the mean microphone position, metres."""
    return np.asarray(positions, dtype=np.float64).mean(axis=0)


def path_lengths(directions: np.ndarray, positions: np.ndarray, near_field: NearField) -> np.ndarray:
    """Path from a source in each direction to each microphone, minus the path to the centroid.

    Parameters
    ----------
    directions : numpy.ndarray
        ``(..., 3)`` unit vectors from the array towards the sources.
    positions : numpy.ndarray
        ``(M, 3)`` microphone positions, metres.
    near_field : NearField
        The propagation model.

    Returns
    -------
    numpy.ndarray
        ``(..., M)`` float64, metres: negative for a microphone that hears the source before the centroid.
        Divide by the speed of sound for seconds.
    """
    u = np.asarray(directions, dtype=np.float64)
    rel = np.asarray(positions, dtype=np.float64) - centroid(positions)
    r = near_field.source_distance
    if r is None:
        return -(u @ rel.T)
    diff = (r * u)[..., None, :] - rel
    return np.sqrt(np.add.reduce(diff * diff, axis=-1)) - r
