"""Renders of the other targets through the housings: ChArUco and circle-grid detections agree with
the exact projection, the scale bar's targets sit where the ground truth says, and the water medium
absorbs red light more than blue, as sea water does."""

import json

import cv2
import numpy as np
import pytest
from conftest import bpy, core, extension

example_rig = core("geometry.examples").example_rig
detect, parse_target = core("imaging.detection").detect, core("imaging.targets").parse_target
names = extension("names")


def render(tmp_path, housing, spec, *, scale=0.5, poses=1, depth=(0.9, 1.4), samples=32, emissive=True,
           water=None, folder="set", tilt=25.0):
    s = bpy.context.scene.uw_stereo
    if names.RIG_ROOT not in bpy.data.objects:
        path = example_rig(housing).scaled(scale).save_json(tmp_path / "rig.json")
        bpy.ops.uw_stereo.load_rig(filepath=str(path))
        bpy.ops.uw_stereo.build_rig()
        s.target_spec, s.emissive_target = spec, emissive
        assert bpy.ops.uw_stereo.add_target() == {'FINISHED'}
        s.pose_count, (s.depth_near, s.depth_far), s.seed, s.max_tilt_deg = poses, depth, 2, tilt
        assert bpy.ops.uw_stereo.generate_poses() == {'FINISHED'}
        s.samples = samples
    if water is not None:
        s.water_medium = water
        s.particles = 200 if water else 0
        assert bpy.ops.uw_stereo.set_water() == {'FINISHED'}
    s.output_dir = str(tmp_path / folder)
    assert bpy.ops.uw_stereo.render_set() == {'FINISHED'}
    out = tmp_path / folder
    return out, json.loads((out / "ground_truth.json").read_text())


def test_charuco_detection_matches_projection(addon, tmp_path):
    """Also catches OpenCV's +0.5 px ChArUco bias (opencv/opencv#25539), which detect() undoes."""
    out, gt = render(tmp_path, "thick_far", "charuco:7x5:50")
    board = parse_target("charuco:7x5:50")
    errors = []
    for side in ("left", "right"):
        found = detect(cv2.imread(str(out / side / "0000.png"), cv2.IMREAD_GRAYSCALE), board)
        assert len(found.ids) >= 20, side
        truth = np.array(gt["images"][0][f"pixels_{side}"])[found.ids]
        errors.append(np.linalg.norm(found.pixels - truth, axis=1))
    errors = np.concatenate(errors)
    assert np.sqrt(np.mean(errors**2)) <= 0.1 and errors.max() <= 0.3, errors


def test_two_plane_target(addon, tmp_path):
    out, gt = render(tmp_path, "tilted", "twoplane:9x6:40", depth=(1.1, 1.4), tilt=10.0)
    target = parse_target("twoplane:9x6:40")
    errors = []
    for side in ("left", "right"):
        found = detect(cv2.imread(str(out / side / "0000.png"), cv2.IMREAD_GRAYSCALE), target)
        assert len(found.ids) == 54 + 28, side  # both boards
        truth = np.array(gt["images"][0][f"pixels_{side}"])
        errors.append(np.linalg.norm(found.pixels - truth[found.ids], axis=1))  # both boards in order
    errors = np.concatenate(errors)
    assert np.sqrt(np.mean(errors**2)) <= 0.1 and errors.max() <= 0.3, errors


def test_circle_grid_centres(addon, tmp_path):
    """Circle centres are biased by perspective and refraction (the image of a circle's centre is not
    the centre of its image): a fraction of a pixel at this size, which the test bounds."""
    out, gt = render(tmp_path, "tilted", "circles:7x5:50", tilt=15.0)
    errors = []
    for side in ("left", "right"):
        detection = detect(cv2.imread(str(out / side / "0000.png"), cv2.IMREAD_GRAYSCALE), parse_target(gt["target"]["spec"]))
        assert detection.found, side
        found, truth = detection.pixels, np.array(gt["images"][0][f"pixels_{side}"])
        # a symmetric grid has no start corner: pair each centre with the nearest true one
        distances = np.linalg.norm(found[:, None] - truth[None], axis=-1)
        assert len(set(distances.argmin(axis=1))) == len(truth)
        errors.append(distances.min(axis=1))
    errors = np.concatenate(errors)
    assert np.sqrt(np.mean(errors**2)) <= 0.3, errors


def test_scale_bar_targets_are_where_the_ground_truth_says(addon, tmp_path):
    out, gt = render(tmp_path, "thin_close", "scalebar:500", depth=(1.2, 1.6))
    points = np.array(gt["images"][0]["points_left_m"])
    assert np.linalg.norm(points[1] - points[0]) == pytest.approx(0.5, abs=1e-12)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    for side in ("left", "right"):
        img = cv2.imread(str(out / side / "0000.png"), cv2.IMREAD_GRAYSCALE)
        truth = np.array(gt["images"][0][f"pixels_{side}"], dtype=np.float32)
        refined = cv2.cornerSubPix(img, (truth + 0.7).reshape(-1, 1, 2), (5, 5), (-1, -1), criteria)
        assert np.abs(refined.reshape(-1, 2) - truth).max() < 0.25, side


def test_water_medium_absorbs_red_most(addon, tmp_path):
    clear, _ = render(tmp_path, "thin_close", "surface:600", scale=0.25, samples=16, water=False, folder="clear",
                      depth=(1.4, 1.6), tilt=10.0)
    murky, _ = render(tmp_path, "thin_close", "surface:600", water=True, folder="murky")
    a = cv2.imread(str(clear / "left" / "0000.png")).astype(float)  # BGR
    b = cv2.imread(str(murky / "left" / "0000.png")).astype(float)
    lit = a.sum(axis=2) > 30  # the target, not the black background
    assert lit.mean() > 0.1 and a[lit].std() > 20  # a textured target fills the view
    ratio = b[lit].mean(axis=0) / a[lit].mean(axis=0)
    blue, red = ratio[0], ratio[2]
    assert red < 0.75 and red < blue - 0.2, ratio
    assert names.MARINE_SNOW in bpy.data.objects
