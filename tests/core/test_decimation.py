"""Decimation: at most the vertices asked for, or as few as an error allows; the error it states is
the error it makes, faces keep their winding, a small mesh is left as it is; ``reconstruct
--max-error-mm`` end to end on a sample pair."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.specimens import Specimens
from uw_stereo_addon.io.ply import read_ply
from uw_stereo_addon.reconstruction.decimation import decimate, decimate_within


def grid_mesh(n=120, bump=0.02):
    """A gently curved n x n grid surface 1.5 m away (metres), two triangles per cell, normals towards +z."""
    u, v = np.meshgrid(np.linspace(-0.5, 0.5, n), np.linspace(-0.4, 0.4, n))
    z = 1.5 + bump * np.sin(6 * u) * np.cos(5 * v)
    points = np.column_stack([u.ravel(), v.ravel(), z.ravel()])
    i = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
    faces = np.vstack([np.column_stack([i, i + 1, i + n]), np.column_stack([i + 1, i + n + 1, i + n])])
    return points, faces


def brute_force_distance(query, points, faces):
    """The distance (M,) of each ``query`` point to the nearest triangle of a mesh, exactly, over
    every triangle (the closest point on its plane where inside it, else on its edges)."""
    a, b, c = (points[faces[:, k]][None] for k in range(3))
    p = query[:, None, :]
    best = np.full(len(query), np.inf)
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    inside_plane = p - np.einsum("mfi,mfi->mf", p - a, n)[..., None] * n
    bary = [np.einsum("mfi,mfi->mf", np.cross(v1 - v0, inside_plane - v0), n) >= 0
            for v0, v1 in ((a, b), (b, c), (c, a))]
    inside = bary[0] & bary[1] & bary[2]
    best = np.min(np.where(inside, np.linalg.norm(p - inside_plane, axis=-1), np.inf), axis=1)
    for v0, v1 in ((a, b), (b, c), (c, a)):  # the edges, for points beyond every face
        e = v1 - v0
        t = np.clip(np.einsum("mfi,mfi->mf", p - v0, e) / np.einsum("mfi,mfi->mf", e, e), 0, 1)
        best = np.minimum(best, np.min(np.linalg.norm(p - (v0 + t[..., None] * e), axis=-1), axis=1))
    return best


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


def test_within_an_error_it_stays_within_it_and_carries_the_vertex_values():
    """``decimate_within``: no original vertex farther off the lighter surface than asked (checked
    from outside, against every triangle), far fewer vertices, the outline kept, and the grey and
    sigma values averaged per new vertex."""
    points, faces = grid_mesh(160)  # 6 mm apart
    for limit in (0.2e-3, 1e-3):
        d = decimate_within(points, faces, limit)
        assert d.max_off_surface_m <= limit and len(d.points) < 0.3 * len(points) and len(d.faces) > len(d.points)
        assert brute_force_distance(points[::29], d.points, d.faces).max() <= limit * (1 + 1e-9)
        assert np.array_equal(d.points.min(axis=0)[:2], points.min(axis=0)[:2])  # the border stays
    grey = np.arange(len(points), dtype=float)
    sigma = np.where(np.arange(len(points)) % 2 == 0, 1e-4, np.nan)
    mean_grey, mean_sigma = d.mean_of(grey), d.mean_of(sigma)
    k = d.cluster[0]
    assert mean_grey[k] == pytest.approx(grey[d.cluster == k].mean())
    has = np.bincount(d.cluster, weights=np.isfinite(sigma)) > 0  # a sigma where one of its originals had
    assert np.nanmax(mean_sigma) == pytest.approx(1e-4) and np.array_equal(np.isfinite(mean_sigma), has)
    with pytest.raises(ValueError, match="max_error"):
        decimate_within(points, faces, 0.0)
    assert len(decimate_within(points[:3] * 1e-3, [[0, 1, 2]], 1.0).points) == 3  # all border: as it was


def test_reconstruct_writes_a_lighter_surface_within_the_error_it_prints(tmp_path):
    """``reconstruct --max-error-mm 1`` on a sample specimen pair: a mesh with a fraction of the
    vertices, its sigmas kept, the error printed within the limit, and its plate (off the
    specimens) still on the true plate."""
    folder = REPO / "sample_projects" / "flat_port_pair" / "specimens"
    gt = json.loads((folder / "ground_truth.json").read_text())
    StereoRig.from_dict(gt["rig"]).save_json(tmp_path / "rig.json")
    image = gt["images"][0]
    left, right = folder / "left" / image["name"], folder / "right" / image["name"]
    out = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "reconstruct", "--rig", str(tmp_path / "rig.json"),
                          "--left", str(left), "--right", str(right), "--range", "0.6", "1.2", "--max-error-mm", "1",
                          "--out", str(tmp_path / "light.ply")],
                         cwd=REPO, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr
    stated = float(re.search(r"within ([0-9.]+) mm of the lighter surface", out.stdout).group(1))
    full = int(re.search(r"^(\d+) points", out.stdout, re.MULTILINE).group(1))
    points, faces, sigma = read_ply(tmp_path / "light.ply", sigma=True)
    assert stated <= 1.0 and len(points) < full / 3 and len(faces) > len(points)
    assert np.isfinite(sigma).mean() > 0.85  # the border keeps its points: some unrefined
    R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
    X = (points - t) @ R
    plate = Specimens()
    free = np.all([np.hypot(X[:, 0] - x, X[:, 1] - y) > r + 0.01 for x, y, _, r in plate.cones + plate.domes], axis=0)
    free &= np.all((X[:, :2] > 0.01) & (X[:, :2] < np.array(plate.plate_m) - 0.01), axis=1)
    assert free.sum() > 100 and np.median(np.abs(X[free, 2])) < 0.15e-3
