"""Poses and rotations, in one place: rigid transforms between frames (metres, radians).

A pose is ``left_from_target`` (R (3, 3), t (3,) metres): X_left = R @ X_target + t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RigFileError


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
    """Rotation vector (3,), radians (axis times angle) -> 3x3 rotation matrix (Rodrigues, by OpenCV)."""
    import cv2

    return cv2.Rodrigues(np.asarray(axis_angle, dtype=float).reshape(3, 1))[0]


def axis_angle_from_rotation(R) -> np.ndarray:
    """3x3 rotation matrix -> rotation vector (3,), radians (the inverse of :func:`rotation_from_axis_angle`)."""
    import cv2

    return cv2.Rodrigues(np.array(R, dtype=float))[0].ravel()


def nearest_rotation(M) -> np.ndarray:
    """The rotation closest to the 3x3 matrix M in the Frobenius norm (SVD; e.g. a float32 matrix, or
    the element-wise median of rotations)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def check_rotation(R, name: str = "R") -> np.ndarray:
    """R as a read-only float array, or a RigFileError naming ``name`` when it is not a finite 3x3
    rotation matrix (orthonormal to 1e-9, determinant +1)."""
    R = np.array(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise RigFileError(f"{name}: expected a finite 3x3 rotation matrix, got shape {R.shape}")
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > 1e-9 or np.linalg.det(R) < 0:
        raise RigFileError(f"{name}: not a rotation matrix (|R R^T - I| = {err:.2g}, det = {np.linalg.det(R):.6g})")
    R.setflags(write=False)
    return R
