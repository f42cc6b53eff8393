"""Lighter meshes by vertex clustering (the vertices of a cube become their mean; faces that collapse
are dropped), with the error it makes stated. Two ways: :func:`decimate` to at most so many
vertices on one grid of cubes (a survey's previews), and :func:`decimate_within` to as few as an
error allows, on cubes that halve until their vertices lie on a plane within it. Metres in, metres out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: :func:`decimate`'s cubes grow by this factor between tries
GROWTH = 1.5


@dataclass(frozen=True)
class Decimated:
    """The lighter mesh: ``points`` (V, 3) m, ``faces`` (F, 3), the (largest) cube size (m), the
    largest distance (m) from an original vertex to the vertex that replaced it, ``cluster`` (N,)
    the new vertex of each original one, and the largest distance (m) of an original vertex off
    the lighter surface (from the plane of the vertices it was merged with; :func:`decimate`:
    the same as max_error_m)."""

    points: np.ndarray
    faces: np.ndarray
    cell_m: float
    max_error_m: float
    cluster: np.ndarray
    max_off_surface_m: float

    def mean_of(self, values: np.ndarray) -> np.ndarray:
        """Per-vertex ``values`` (N, ...) of the original mesh averaged over each new vertex's
        originals (NaN ignored; NaN where all are)."""
        values = np.asarray(values, dtype=float)
        total = np.zeros((len(self.points),) + values.shape[1:])
        count = np.zeros_like(total)
        finite = np.isfinite(values)
        np.add.at(total, self.cluster, np.where(finite, values, 0.0))
        np.add.at(count, self.cluster, finite)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, total / count, np.nan)


def _checked(points, faces):
    return np.asarray(points, dtype=float).reshape(-1, 3), np.asarray(faces, dtype=np.int64).reshape(-1, 3)


def _merged(points: np.ndarray, faces: np.ndarray, cluster: np.ndarray):
    """(the clusters' mean points (V, 3), the faces that do not collapse, each kept once with its
    winding, the largest distance from a vertex to its cluster's mean) for ``cluster`` (N,) ids 0..V-1."""
    counts = np.bincount(cluster)
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, cluster, points)
    merged /= np.maximum(counts, 1)[:, None]
    new_faces = cluster[faces]
    keep = (new_faces[:, 0] != new_faces[:, 1]) & (new_faces[:, 1] != new_faces[:, 2]) & \
        (new_faces[:, 0] != new_faces[:, 2])
    new_faces = new_faces[keep]
    if len(new_faces):  # faces that became the same triangle: one kept, its winding (normal) as it was
        new_faces = new_faces[np.sort(np.unique(np.sort(new_faces, axis=1), axis=0, return_index=True)[1])]
    moved = float(np.max(np.linalg.norm(points - merged[cluster], axis=1))) if len(points) else 0.0
    return merged, new_faces, moved


def decimate(points, faces, max_points: int) -> Decimated:
    """``points`` (N, 3) and ``faces`` (F, 3) with at most ``max_points`` vertices: cubes grown
    from the size that would leave about that many on a surface seen face-on, by GROWTH until few
    enough remain (a mesh already small enough is returned as it is, error 0)."""
    points, faces = _checked(points, faces)
    if max_points < 3:
        raise ValueError(f"max_points: expected 3 or more, got {max_points}")
    if len(points) <= max_points:
        return Decimated(points, faces, 0.0, 0.0, np.arange(len(points)), 0.0)
    lo, extent = points.min(axis=0), np.ptp(points, axis=0)
    span = np.sort(extent)[1:]  # the two largest extents: a surface's area
    cell = max(float(np.sqrt(span[0] * span[1] / max_points)), float(extent.max()) / max_points, 1e-9)
    while True:
        _, cluster = np.unique(np.floor((points - lo) / cell).astype(np.int64), axis=0, return_inverse=True)
        if cluster.max() < max_points:
            break
        cell *= GROWTH
    merged, new_faces, moved = _merged(points, faces, cluster.ravel())
    return Decimated(merged, new_faces, cell, moved, cluster.ravel(), moved)


def _plane_misfit(points: np.ndarray, group: np.ndarray, count: int) -> np.ndarray:
    """(count,) the largest distance of each group's points (``group`` (M,) ids) from the group's
    least-squares plane (m; 0 for groups of 1-3 points on their plane)."""
    n = np.bincount(group, minlength=count).astype(float)
    mean = np.zeros((count, 3))
    np.add.at(mean, group, points)
    mean /= np.maximum(n, 1)[:, None]
    d = points - mean[group]
    scatter = np.zeros((count, 3, 3))
    np.add.at(scatter, group, d[:, :, None] * d[:, None, :])
    normal = np.linalg.eigh(scatter)[1][:, :, 0]  # the direction of least spread
    worst = np.zeros(count)
    np.maximum.at(worst, group, np.abs(np.einsum("ni,ni->n", d, normal[group])))
    return worst


def surface_distance(query: np.ndarray, points: np.ndarray, faces: np.ndarray, *, nearest: int = 16) -> np.ndarray:
    """(M,) the distance (m) of each ``query`` point (M, 3) to a mesh (``points``, ``faces``): the
    least exact point-triangle distance over the triangles of the ``nearest`` corners or centroids
    (so a long triangle is found by its corners too; never less than the true distance; inf
    without faces)."""
    from scipy.spatial import cKDTree

    query = np.asarray(query, float).reshape(-1, 3)
    if len(faces) == 0:
        return np.full(len(query), np.inf)
    tri = points[faces]
    marks = np.concatenate([tri.mean(axis=1), tri[:, 0], tri[:, 1], tri[:, 2]])  # each triangle 4 times
    k = min(nearest, len(marks))
    _, near = cKDTree(marks).query(query, k=k)
    near = near.reshape(len(query), k) % len(faces)
    a, b, c = (tri[near, i] for i in range(3))  # (M, k, 3)
    p = query[:, None, :]
    n = np.cross(b - a, c - a)
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
    foot = p - np.einsum("mki,mki->mk", p - a, n)[..., None] * n  # on the triangle's plane
    inside = np.all([np.einsum("mki,mki->mk", np.cross(v1 - v0, foot - v0), n) >= 0
                     for v0, v1 in ((a, b), (b, c), (c, a))], axis=0)
    best = np.where(inside, np.linalg.norm(p - foot, axis=-1), np.inf)
    for v0, v1 in ((a, b), (b, c), (c, a)):  # else the nearest point of an edge
        e = v1 - v0
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.clip(np.einsum("mki,mki->mk", p - v0, e) / np.einsum("mki,mki->mk", e, e), 0.0, 1.0)
        best = np.fmin(best, np.linalg.norm(p - (v0 + np.nan_to_num(t)[..., None] * e), axis=-1))
    return best.min(axis=1)


def _clusters_within(points, free, cap, lo, size, max_error_m, finest):
    """Cluster ids (N,) (-1: alone) and each cluster's cube size: cubes from ``size`` down,
    halving, a cube kept where its ``free`` vertices lie within ``max_error_m`` of their plane and
    every one of them allows cubes that large (``cap`` (N,) m)."""
    cluster = np.full(len(points), -1, np.int64)
    sizes = []
    free = free.copy()
    cell = size
    while free.any() and cell >= finest:
        idx = np.flatnonzero(free)
        _, group = np.unique(np.floor((points[idx] - lo) / cell).astype(np.int64), axis=0, return_inverse=True)
        group = group.ravel()
        count = group.max() + 1
        allowed = np.full(count, np.inf)
        np.minimum.at(allowed, group, cap[idx])
        ok = (_plane_misfit(points[idx], group, count) <= max_error_m) & (allowed >= cell)
        take = ok[group]
        cluster[idx[take]] = (np.cumsum(ok) - 1 + len(sizes))[group[take]]
        sizes += [cell] * int(ok.sum())
        free[idx[take]] = False
        cell /= 2
    return cluster, np.array(sizes)


def decimate_within(points, faces, max_error_m: float) -> Decimated:
    """``points`` (N, 3) and ``faces`` (F, 3) as light as vertex clustering makes them while every
    vertex of a face lies within ``max_error_m`` (m) of the lighter surface (measured:
    :func:`surface_distance`): cubes from the mesh's size down, halving, each kept where its
    vertices lie on a plane within that error; where a vertex still ends farther from the lighter
    surface, its cube's vertices allow only smaller cubes and all is clustered again. The border
    vertices (on an edge of one face) stay where they are, so the outline does not shrink.
    ``max_off_surface_m`` of the result: the measured largest distance; ``max_error_m``: the
    largest move of a vertex."""
    points, faces = _checked(points, faces)
    if not (np.isfinite(max_error_m) and max_error_m > 0):
        raise ValueError(f"max_error: expected a positive distance, got {max_error_m * 1e3:g} mm")
    if len(points) == 0 or len(faces) == 0:
        return Decimated(points, faces, 0.0, 0.0, np.arange(len(points)), 0.0)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, count = np.unique(edges, axis=0, return_counts=True)
    free = np.ones(len(points), bool)
    free[unique[count == 1].ravel()] = False  # the border
    counted = np.zeros(len(points), bool)
    counted[faces.ravel()] = True
    lo, size = points.min(axis=0), float(np.ptp(points, axis=0).max()) + 1e-9
    finest = max_error_m / np.sqrt(3)  # no vertex of a cube this small moves farther than the error
    cap = np.full(len(points), np.inf)
    while True:
        cluster, sizes = _clusters_within(points, free, cap, lo, size, max_error_m, finest)
        alone = cluster < 0
        cluster[alone] = len(sizes) + np.arange(alone.sum())
        merged, new_faces, _ = _merged(points, faces, cluster)
        distance = surface_distance(points[counted], merged, new_faces)
        far = np.flatnonzero(counted)[distance > max_error_m]
        # the cubes of those vertices and of their faces' other vertices: half the size next time
        involved = np.unique(faces[np.isin(faces, far).any(axis=1)])
        involved = involved[~alone[involved]]
        if len(involved) == 0:  # only vertices left as they were: nothing smaller to try
            break
        worse = np.isin(cluster, np.unique(cluster[involved]))
        cap[worse] = sizes[cluster[worse]] / 2
    moved = float(np.max(np.linalg.norm(points - merged[cluster], axis=1)[counted]))
    return Decimated(merged, new_faces, float(sizes.max()) if len(sizes) else 0.0, moved, cluster,
                     float(distance.max()))
