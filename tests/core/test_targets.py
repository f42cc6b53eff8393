"""Targets as exact geometry, their spec strings, and the pose sampler."""

import cv2
import numpy as np
import pytest

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.imaging.synthetic import distortion_canvas, sample_poses, visible_in_both
from uw_stereo_addon.imaging.targets import (
    BLACK,
    Charuco,
    Chessboard,
    CircleGrid,
    Specimens,
    Surface,
    TargetSpecError,
    parse_target,
)

SPECS = ["chessboard:9x6:40", "charuco:11x8:40", "twoplane:9x6:40", "circles:7x5:40", "scalebar:500", "specimens", "surface:400"]


@pytest.mark.parametrize("spec", SPECS)
def test_spec_round_trip_and_mesh_faces_the_camera(spec):
    target = parse_target(spec)
    assert target.spec == spec and target.to_dict()["spec"] == spec
    mesh = target.mesh()
    assert len(mesh.faces) == len(mesh.materials)
    v = mesh.vertices
    normals = np.array([np.cross(v[f[1]] - v[f[0]], v[f[2]] - v[f[0]]) for f in mesh.faces])
    assert (normals[:, 2] <= 1e-12).all()  # printed side towards -z (the camera), or sideways
    assert np.isfinite(target.points).all() and target.outline.shape[1:] == (3,)


def test_chessboard_corners_are_mesh_vertices_between_dark_squares():
    board = Chessboard(cols=9, rows=6, square_m=0.04)
    mesh = board.mesh()
    np.testing.assert_allclose(board.points[:3], [[0, 0, 0], [0.04, 0, 0], [0.08, 0, 0]])
    for p in board.points:
        touching = [k for k, f in enumerate(mesh.faces) if np.any(np.all(np.isclose(mesh.vertices[f], p), axis=1))]
        assert len(touching) == 4 and sum(mesh.materials[k] == BLACK for k in touching) == 2


def test_charuco_mesh_is_opencvs_board():
    """Drawing our mesh's dark cells gives cv2's own board image, so the ids and corners match."""
    board = Charuco(cols=5, rows=4, square_m=0.04)
    mesh = board.mesh()
    cell = board.square_m / board.CELLS_PER_SQUARE
    centres = np.array([mesh.vertices[f].mean(axis=0) for f in mesh.faces])
    ij = np.floor(centres[:, :2] / cell + 1e-9).astype(int)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < 40) & (ij[:, 1] >= 0) & (ij[:, 1] < 32)
    drawn = np.full((32, 40), 255, np.uint8)
    drawn[ij[inside, 1], ij[inside, 0]] = np.where(mesh.materials[inside] == BLACK, 0, 255)
    reference = board.cv2_board().generateImage((40, 32), marginSize=0, borderBits=1)
    np.testing.assert_array_equal(drawn, reference)
    assert (mesh.materials[~inside] != BLACK).all()  # white margin
    np.testing.assert_allclose(board.points[0], [0.04, 0.04, 0.0])


def test_circle_disks_have_the_exact_area_and_centre():
    grid = CircleGrid(cols=4, rows=3, spacing_m=0.04)
    mesh = grid.mesh()
    disk = mesh.vertices[mesh.faces[1]]
    x, y = disk[:, 0], disk[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
    assert area == pytest.approx(np.pi * 0.01**2, rel=1e-12)
    np.testing.assert_allclose(disk.mean(axis=0), grid.points[0], atol=1e-15)


def test_two_plane_target_is_a_right_angle():
    target = parse_target("twoplane:9x6:40")
    a, b = target.points[:54], target.points[54:]
    assert len(b) == 7 * 4
    normal_a = np.cross(a[1] - a[0], a[9] - a[0])
    normal_b = np.cross(b[1] - b[0], b[7] - b[0])
    assert abs(normal_a @ normal_b) < 1e-12  # perpendicular planes
    np.testing.assert_allclose(np.linalg.norm(a[1] - a[0]), 0.04)
    assert a[:, 2].max() < 0 and b[:, 2].max() < 0  # all corners in front of the spine


def test_specimen_heights_and_surface_geometry():
    plate = Specimens()
    np.testing.assert_allclose(plate.heights_m * 1e3, [25, 25, 25, 35, 40])
    apex, base = plate.points[:5], plate.points[5:]
    np.testing.assert_allclose(base[:, 2] - apex[:, 2], plate.heights_m)
    assert plate.mesh().vertices[:, 2].min() == pytest.approx(-0.040)
    v = plate.mesh().vertices  # what Cycles renders: the height function is its surface (bases sit 0.1 mm in)
    np.testing.assert_allclose(v[:, 2], plate.height(v[:, 0], v[:, 1]), atol=1.01e-4)
    np.testing.assert_allclose(plate.height(apex[:, 0], apex[:, 1]), apex[:, 2])
    surface = Surface(size_m=0.4)
    v = surface.mesh().vertices
    np.testing.assert_allclose(v[:, 2], surface.height(v[:, 0], v[:, 1]))
    assert 0.01 < -v[:, 2].min() < 0.04


@pytest.mark.parametrize("spec, match", [
    ("chessboard:9x9:40", "cols and rows must differ"),
    ("chessboard:1x6:40", "at least 2x2"),
    ("chessboard:9x6:-4", "positive"),
    ("chessboard:9-6:40", "expected chessboard"),
    ("charuco:12x10:30", "DICT_4X4_50 has 50"),
    ("scalebar:20", "length must exceed"),
    ("dots", "expected chessboard"),
])
def test_bad_specs(spec, match):
    with pytest.raises(TargetSpecError, match=match):
        parse_target(spec)


def test_poses_are_visible_deterministic_and_spread():
    rig = example_rig("tilted")
    board = parse_target("chessboard:9x6:40")
    poses = sample_poses(rig, board.outline, 9, depth_range_m=(1.0, 2.5), seed=4)
    again = sample_poses(rig, board.outline, 9, depth_range_m=(1.0, 2.5), seed=4)
    assert all(np.array_equal(a.t, b.t) and np.array_equal(a.R, b.R) for a, b in zip(poses, again))
    centres = []
    for p in poses:
        X = p.apply(board.outline)
        assert visible_in_both(rig, X, margin_px=10)
        assert 1.0 <= p.apply(board.outline.mean(axis=0))[2] <= 2.5 + 1e-9
        np.testing.assert_allclose(p.R @ p.R.T, np.eye(3), atol=1e-12)
        centres.append(rig.left.project(p.apply(board.outline.mean(axis=0))).pixels)
    centres = np.array(centres)
    assert np.ptp(centres[:, 0]) > 600 and np.ptp(centres[:, 1]) > 400  # the whole image, not one spot


def test_distortion_canvas_maps_back_exactly():
    cam = example_rig("air").left.pinhole
    (W, H, x0, y0), map_x, map_y = distortion_canvas(cam)
    assert W > 1600 or H > 1200
    # the source of pixel (u, v) is the undistorted image of the same ray
    u, v = 100, 900
    src = np.array([map_x[v, u] + x0, map_y[v, u] + y0])
    ray = cam.backproject([u, v])
    undistorted = cam.K @ (ray / ray[2])
    np.testing.assert_allclose(src, undistorted[:2], atol=1e-3)  # float32 maps
    assert map_x.dtype == np.float32 and map_x.shape == (1200, 1600)
    assert cv2.remap(np.zeros((H, W), np.uint8), map_x, map_y, cv2.INTER_LINEAR).shape == (1200, 1600)
