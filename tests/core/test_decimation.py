"""Decimation for viewing: at most the vertices asked for, the error it states is the error it makes,
faces keep their winding, a small mesh is left as it is."""

import numpy as np
import pytest

from uw_stereo_addon.reconstruction.decimation import decimate


def grid_mesh(n=120, bump=0.02):
    """A gently curved n x n grid surface 1.5 m away (metres), two triangles per cell, normals towards +z."""
    u, v = np.meshgrid(np.linspace(-0.5, 0.5, n), np.linspace(-0.4, 0.4, n))
    z = 1.5 + bump * np.sin(6 * u) * np.cos(5 * v)
    points = np.column_stack([u.ravel(), v.ravel(), z.ravel()])
    i = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
    faces = np.vstack([np.column_stack([i, i + 1, i + n]), np.column_stack([i + 1, i + n + 1, i + n])])
    return points, faces


def normals(points, faces):
    n = np.cross(points[faces[:, 1]] - points[faces[:, 0]], points[faces[:, 2]] - points[faces[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.mark.parametrize("target", [200, 2000])
def test_at_most_the_vertices_asked_with_its_true_error(target):
    points, faces = grid_mesh()
    d = decimate(points, faces, target)
    assert 0.3 * target <= len(d.points) <= target and len(d.faces) > len(d.points)
    # the stated error is the distance from each original vertex to its cube's mean: check it from outside
    cube = np.floor((points - points.min(0)) / d.cell_m).astype(int)
    _, cluster = np.unique(cube, axis=0, return_inverse=True)
    means = np.array([points[cluster.ravel() == k].mean(0) for k in range(cluster.max() + 1)])
    assert d.max_error_m == pytest.approx(np.max(np.linalg.norm(points - means[cluster.ravel()], axis=1)), rel=1e-12)
    assert d.max_error_m <= d.cell_m * np.sqrt(3)
    assert np.all(normals(points, faces)[:, 2] > 0) and np.all(normals(d.points, d.faces)[:, 2] > 0)  # winding kept


def test_a_small_mesh_is_left_as_it_is():
    points, faces = grid_mesh(10)
    d = decimate(points, faces, 1000)
    assert d.points is not None and len(d.points) == 100 and d.max_error_m == 0.0
    with pytest.raises(ValueError, match="max_points"):
        decimate(points, faces, 2)
