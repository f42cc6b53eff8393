"""Blender's Z-up world and the rig frame: the one transform between them (docs/conventions.md).

The rig frame is the left camera's OpenCV frame (x right, y down, z forward, metres). As built in
Blender the rig looks along world +Y with Z up: rig x -> world +X, rig y (down) -> world -Z, rig z
(forward) -> world +Y, a rotation of +90 deg about X. Whatever is placed in the world from rig-frame
coordinates (the virtual rig, a survey's merged model) goes through :func:`world_from_rig`.
"""

from __future__ import annotations

import numpy as np

_WORLD_FROM_RIG = np.array([[1.0, 0.0, 0.0, 0.0],
                            [0.0, 0.0, 1.0, 0.0],
                            [0.0, -1.0, 0.0, 0.0],
                            [0.0, 0.0, 0.0, 1.0]])


def world_from_rig() -> np.ndarray:
    """The 4x4 placing rig-frame (OpenCV) coordinates in Blender's Z-up world (a copy)."""
    return _WORLD_FROM_RIG.copy()


def to_world(points_rig: np.ndarray) -> np.ndarray:
    """Rig-frame points (..., 3) m -> Blender's Z-up world (..., 3) m."""
    return np.asarray(points_rig, dtype=float) @ _WORLD_FROM_RIG[:3, :3].T
