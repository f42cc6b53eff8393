"""Lighter meshes for viewing: vertex clustering on a grid of cubes (every vertex in a cube becomes
their mean; faces that collapse are dropped), with the error it makes stated. Metres in, metres out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Decimated:
    """The lighter mesh: ``points`` (V, 3) m, ``faces`` (F, 3), the cube size (m) and the largest
    distance (m) from an original vertex to the vertex that replaced it."""

    points: np.ndarray
    faces: np.ndarray
    cell_m: float
    max_error_m: float


def decimate(points, faces, max_points: int) -> Decimated:
    """``points`` (N, 3) and ``faces`` (F, 3) with at most ``max_points`` vertices: cubes grown
    from the size that would leave about that many on a surface seen face-on, doubled until few
    enough remain (a mesh already small enough is returned as it is, error 0)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if max_points < 3:
        raise ValueError(f"max_points: expected 3 or more, got {max_points}")
    if len(points) <= max_points:
        return Decimated(points, faces, 0.0, 0.0)
    lo, extent = points.min(axis=0), np.ptp(points, axis=0)
    span = np.sort(extent)[1:]  # the two largest extents: a surface's area
    cell = max(float(np.sqrt(span[0] * span[1] / max_points)), float(extent.max()) / max_points, 1e-9)
    while True:
        keys = np.floor((points - lo) / cell).astype(np.int64)
        _, cluster, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        cluster = cluster.ravel()
        if len(counts) <= max_points:
            break
        cell *= 1.5
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, cluster, points)
    merged /= counts[:, None]
    new_faces = cluster[faces]
    keep = (new_faces[:, 0] != new_faces[:, 1]) & (new_faces[:, 1] != new_faces[:, 2]) & \
        (new_faces[:, 0] != new_faces[:, 2])
    new_faces = new_faces[keep]
    if len(new_faces):  # faces that became the same triangle: one kept, its winding (normal) as it was
        new_faces = new_faces[np.sort(np.unique(np.sort(new_faces, axis=1), axis=0, return_index=True)[1])]
    error = float(np.max(np.linalg.norm(points - merged[cluster], axis=1)))
    return Decimated(merged, new_faces, cell, error)
