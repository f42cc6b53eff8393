"""Poses and rotations, in one place: rigid transforms between frames (metres, radians).

A pose is ``left_from_target`` (R (3, 3), t (3,) metres): X_left = R @ X_target + t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pose:
    """X_left = R @ X_target + t (t in metres)."""

    R: np.ndarray
    t: np.ndarray

    def apply(self, points_target: np.ndarray) -> np.ndarray:
        return np.asarray(points_target) @ self.R.T + self.t

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous left_from_target."""
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = self.R, self.t
        return M

    def to_dict(self) -> dict:
        return {"R": self.R.tolist(), "t_m": self.t.tolist()}


def rotation_from_axis_angle(axis_angle) -> np.ndarray:
    """Rodrigues: rotation vector (3,) in radians -> 3x3 rotation matrix."""
    v = np.asarray(axis_angle, dtype=float)
    theta = np.linalg.norm(v)
    if theta < 1e-15:
        return np.eye(3)
    k = v / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx

