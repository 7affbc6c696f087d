"""Helpers shared by the model tests (a module of its own: ``conftest`` names clash across test folders)."""

from __future__ import annotations

import numpy as np

from polycheck.tracks import Track


def straight_track(
    speed: float = 10.0,
    yaw: float = 0.3,
    duration: float = 6.0,
    track_id: str = "1",
    scene: str = "Test/scene",
    x0: float = 5.0,
    y0: float = -3.0,
    step: float = 0.1,
) -> Track:
    """A constant-velocity vehicle track (box 4.5 x 1.8 m)."""
    t = step * np.arange(round(duration / step) + 1)
    poses = np.stack(
        [x0 + speed * t * np.cos(yaw), y0 + speed * t * np.sin(yaw), np.full_like(t, yaw)], axis=1
    )
    return Track(scene, track_id, "vehicle", t, poses, 4.5, 1.8)
