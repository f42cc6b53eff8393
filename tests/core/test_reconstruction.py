"""Dense reconstruction on the sample's rendered specimen plate: the plate comes out flat and in
place (against the renders' truth), the PLY round trip, and the errors."""

import json

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import load_grey
from uw_stereo_addon.imaging.specimens import Specimens
from uw_stereo_addon.io.ply import PlyError, read_ply, write_ply
from uw_stereo_addon.reconstruction.dense import ReconstructionError, grid_faces, reconstruct_pair, write_surface
from uw_stereo_addon.rectification.correction import rectify
from uw_stereo_addon.rectification.images import StereoMaps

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
    path = write_ply(tmp_path / "s.ply", s.points, s.grey, s.faces)
    v, f = read_ply(path)
    assert np.allclose(v, s.points, atol=1e-6) and np.array_equal(f, s.faces)
    with pytest.raises(Exception, match="already exists"):
        write_ply(path, s.points, s.grey, s.faces)
    assert read_ply(path, sigma=True)[2] is None  # written without sigmas
    refined = write_surface(tmp_path / "refined.ply", s)  # the refined surface: with its sigmas (NaN: none)
    v, f, sigma = read_ply(refined, sigma=True)
    assert np.allclose(v, s.points, atol=1e-6) and np.allclose(sigma, s.sigma_m, rtol=1e-6, equal_nan=True)
    assert np.isfinite(sigma).mean() > 0.97 and np.nanmedian(sigma) < 0.2e-3
    body = bytearray(refined.read_bytes())
    start = body.index(b"end_header\n") + len(b"end_header\n")
    body[start + 15:start + 19] = np.float32(-1.0).tobytes()  # the first vertex's sigma
    (tmp_path / "negative.ply").write_bytes(bytes(body))
    with pytest.raises(PlyError, match="negative sigma"):
        read_ply(tmp_path / "negative.ply", sigma=True)
    (tmp_path / "bad.ply").write_bytes(b"not a ply")
    with pytest.raises(PlyError, match="not a PLY"):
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


@pytest.mark.parametrize("sample", ["flat_port_pair", "dome_port_pair"])
def test_the_sets_pairs_in_one_model(sample):
    """COLMAP on the rectified sample pairs with the rig known, then the exact adjustment of all
    poses and points in the original pixels, again after the pixels' photometric refinement: every
    pair registered, the points on the plate to 0.06 mm median, 0.2 mm at 90 % (measured 0.02-0.04
    and 0.08-0.11; with COLMAP's keypoints 0.10-0.12 and 0.36-0.50, with COLMAP's poses alone 0.23
    and 0.92, so this fails without either), every pair's pose within 0.3 mm and 0.02 deg of the
    renders' truth (keypoints: up to 0.37 mm and 0.029 deg); the same through the decentred domes."""
    from uw_stereo_addon.imaging.imagesets import read_stereo_set
    from uw_stereo_addon.reconstruction.sfm import SfmError, reconstruct_set

    SPECIMENS = REPO / "sample_projects" / sample / "specimens"
    gt = json.loads((SPECIMENS / "ground_truth.json").read_text())
    rig = StereoRig.from_dict(gt["rig"])
    model = reconstruct_set(rig, read_stereo_set(SPECIMENS), (0.6, 1.2))
    assert len(model.left_from_reference) == 4 and len(model.points) > 1000
    assert np.allclose(model.left_from_reference[model.reference], np.eye(4), atol=1e-9)
    image = next(i for i in gt["images"] if i["name"].startswith(model.reference))
    R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
    X = (model.points - t) @ R
    plate = Specimens()
    free = np.all([np.hypot(X[:, 0] - x, X[:, 1] - y) > r + 0.01 for x, y, _, r in plate.cones + plate.domes], axis=0)
    z = np.abs(X[free, 2])
    assert np.median(z) < 0.06e-3 and np.percentile(z, 90) < 0.2e-3
    # the other pairs' poses: their plate (from the renders' truth) where the model puts it
    for stem, M in model.left_from_reference.items():
        other = next(i for i in gt["images"] if i["name"].startswith(stem))
        true_left_from_ref = np.eye(4)
        Ro, to = np.array(other["left_from_target"]["R"]), np.array(other["left_from_target"]["t_m"])
        true_left_from_ref[:3, :3], true_left_from_ref[:3, 3] = Ro @ R.T, to - Ro @ R.T @ t
        assert np.linalg.norm(M[:3, 3] - true_left_from_ref[:3, 3]) < 0.3e-3
        cos = (np.trace(M[:3, :3] @ true_left_from_ref[:3, :3].T) - 1) / 2
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 0.02
    with pytest.raises(SfmError, match="at least 2"):
        reconstruct_set(rig, read_stereo_set(SPECIMENS).__class__(
            names=("0000.png",), left_paths=(SPECIMENS / "left" / "0000.png",),
            right_paths=(SPECIMENS / "right" / "0000.png",), image_size=rig.left.image_size), (0.6, 1.2))


def test_refined_observations_whose_patches_overlap_widen_the_pose_sigmas():
    """A refined observation's 15x15 px patch shares pixels with those of its neighbours in the same
    image: on a grid every 5 px a point's patch meets (sum over the 5x5 neighbours within 15 px of
    (1 - |dx|/15)(1 - |dy|/15)) = 9 patches' worth of pixels, so the sigmas widen by sqrt(9) = 3 (a
    little less at the grid's edges); every 7.5 px by 2; 15 px apart, not at all; observations in
    another image do not count; each pair has its own factor."""
    from uw_stereo_addon.reconstruction.adjustment import Observations
    from uw_stereo_addon.reconstruction.tracks import shared_pixel_factors

    def grid(step, pair=0, images=1):
        g = np.arange(60) * step
        px = np.tile(np.stack(np.meshgrid(g, g), -1).reshape(-1, 2), (images, 1))
        right = np.repeat(np.arange(images) == 1, 3600)
        return Observations(np.full(len(px), pair), right, np.tile(np.arange(3600), images), px)

    def factors(*grids):
        return shared_pixel_factors(Observations(*(np.concatenate([getattr(g, k) for g in grids])
                                                   for k in ("pair", "right", "point", "pixels"))), 3)

    f = factors(grid(5.0), grid(7.5, pair=1))
    assert 2.93 < f[0] < 3.0 and 1.97 < f[1] < 2.0 and f[2] == 1.0  # pair 2 has no observations
    assert factors(grid(15.0))[0] == 1.0
    assert factors(grid(5.0, images=2))[0] == pytest.approx(f[0])
