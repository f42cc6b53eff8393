"""Dense reconstruction on the sample's rendered specimen plate: the plate comes out flat and in
place (against the renders' truth), the PLY round trip, and the errors."""

import json

import numpy as np
import pytest

from conftest import REPO
from uw_stereo_addon.correction import rectify
from uw_stereo_addon.imagesets import load_grey
from uw_stereo_addon.reconstruction import ReconstructionError, grid_faces, read_ply, reconstruct_pair, write_ply
from uw_stereo_addon.rectified_images import StereoMaps
from uw_stereo_addon.rig import StereoRig
from uw_stereo_addon.targets import Specimens

SPECIMENS = REPO / "sample_projects" / "flat_port_pair" / "specimens"


@pytest.fixture(scope="module")
def surface():
    gt = json.loads((SPECIMENS / "ground_truth.json").read_text())
    rig = StereoRig.from_dict(gt["rig"])
    rectification = rectify(rig, (0.6, 1.2))
    image = gt["images"][0]
    left, right = load_grey(SPECIMENS / "left" / image["name"]), load_grey(SPECIMENS / "right" / image["name"])
    return rectification, image, reconstruct_pair(rectification, StereoMaps(rectification), left, right), (left, right)


def test_the_plate_comes_out_flat_and_in_place(surface):
    _, image, s, _ = surface
    R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
    X = (s.points - t) @ R  # target frame: the plate is z = 0
    plate = Specimens()
    w, h = plate.plate_m
    free = np.all([np.hypot(X[:, 0] - x, X[:, 1] - y) > r + 0.01 for x, y, _, r in plate.cones + plate.domes], axis=0)
    on = free & (X[:, 0] > 0.01) & (X[:, 0] < w - 0.01) & (X[:, 1] > 0.01) & (X[:, 1] < h - 0.01)
    assert on.sum() > 5000
    assert np.median(np.abs(X[on, 2])) < 1.0e-3  # mm-true at 0.85 m from 800x600 images
    assert len(s.faces) > len(s.points)  # a mesh, not only points
    assert np.median(s.gap_m) < 0.2e-3


def test_ply_round_trip_and_no_silent_overwrite(surface, tmp_path):
    s = surface[2]
    path = write_ply(tmp_path / "s.ply", s)
    v, f = read_ply(path)
    assert np.allclose(v, s.points, atol=1e-6) and np.array_equal(f, s.faces)
    with pytest.raises(Exception, match="already exists"):
        write_ply(path, s)
    (tmp_path / "bad.ply").write_bytes(b"not a ply")
    with pytest.raises(ReconstructionError, match="not a PLY"):
        read_ply(tmp_path / "bad.ply")


def test_no_matches_and_bad_settings_are_errors(surface):
    rectification, _, _, (left, right) = surface
    maps = StereoMaps(rectification)
    with pytest.raises(ReconstructionError, match="no matches"):
        reconstruct_pair(rectification, maps, left, np.zeros_like(right))
    with pytest.raises(ReconstructionError, match="odd"):
        reconstruct_pair(rectification, maps, left, right, block_px=4)


def test_no_faces_across_depth_jumps():
    index = np.arange(9).reshape(3, 3)
    depth = np.array([[1.0, 1.0, 2.0], [1.0, 1.0, 2.0], [1.0, 1.0, 2.0]])
    faces = grid_faces(index, depth, 0.05)
    assert len(faces) == 4 and not np.isin(faces, [2, 5, 8]).any()
