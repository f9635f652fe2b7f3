"""Helpers of the tracking tests: run a tracker on a synthetic stream and read the ids it gave."""

from __future__ import annotations

import numpy as np

from flowears.blocks.track.groups import Lifecycle
from flowears.blocks.track.synthetic import angle_deg

FRAME_DT = 512 / 48000      # seconds per frame at the default 48 kHz, hop 512
# The synthetic streams were tuned with the C library's cube-demo threshold (graphs/manyears.yaml's too);
# the block default is the paper's 0.5.
CUBE_DEMO = {"new_threshold": 0.1}


def lifecycle(**changes) -> Lifecycle:
    """The tests' life cycle: the group's defaults, the cube demo's ``new_threshold``, and ``changes``."""
    return Lifecycle(**{**CUBE_DEMO, **changes})


def run(tracker, potentials: np.ndarray) -> np.ndarray:
    """Tracks ``(T, S, 5)`` of a plain tracker (``.step`` per frame)."""
    return np.array([tracker.step(frame) for frame in potentials])


def matched_ids(tracks: np.ndarray, truth: np.ndarray, tol_deg: float = 10.0) -> np.ndarray:
    """Per frame, the id of the confirmed track closest to ``truth`` within ``tol_deg``, else -1."""
    out = np.full(len(tracks), -1)
    for t, frame in enumerate(tracks):
        rows = frame[frame[:, 0] >= 0]
        if rows.size and np.isfinite(truth[t, 0]):
            ang = angle_deg(rows[:, 1:4], truth[t])
            k = int(np.argmin(ang))
            if ang[k] < tol_deg:
                out[t] = int(rows[k, 0])
    return out


def track_error(tracks: np.ndarray, truth: np.ndarray, track_id: int) -> np.ndarray:
    """Angle (degrees) between track ``track_id`` and ``truth`` per frame (NaN where absent)."""
    err = np.full(len(tracks), np.nan)
    for t, frame in enumerate(tracks):
        rows = frame[frame[:, 0] == track_id]
        if rows.size:
            err[t] = angle_deg(rows[0, 1:4], truth[t])
    return err


def majority(ids: np.ndarray) -> int:
    """Most frequent id >= 0 (``-1`` if none)."""
    ids = ids[ids >= 0]
    return int(np.bincount(ids).argmax()) if ids.size else -1


def all_ids(tracks: np.ndarray) -> set[int]:
    """Every id that appears on the output."""
    ids = tracks[:, :, 0]
    return {int(i) for i in np.unique(ids[ids >= 0])}
