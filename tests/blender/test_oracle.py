"""The oracle: Cycles renders of a chessboard through the virtual housings, detected with OpenCV,
agree with RefractiveCamera.project of the true corners. This pins the pixel centres, the y flip,
sensor fit, shift, pixel aspect and the port construction (relative IORs, normals) for good.

Rendered at 800x600 (half the 1600x1200 example rigs) to keep the suite fast; the full-resolution
figures come from benchmarks/render_oracle.py.
"""

import json

import cv2
import numpy as np
import pytest

from conftest import ADDON, bpy
from importlib import import_module

from uw_stereo_addon.examples import HOUSINGS, example_rig

SCALE = 0.5
BOARD = "chessboard:9x6:40"


def detect(path, board):
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    ok, corners = cv2.findChessboardCornersSB(img, (board.cols, board.rows), flags=cv2.CALIB_CB_ACCURACY)
    return corners.reshape(-1, 2) if ok else None


def corner_errors(found, truth):
    """Distances (px) between detected and true corners, resolving the board's 180 deg ambiguity."""
    e = np.linalg.norm(found - truth, axis=1)
    e_rev = np.linalg.norm(found[::-1] - truth, axis=1)
    return e if e.mean() <= e_rev.mean() else e_rev


@pytest.mark.parametrize("housing", sorted(HOUSINGS))
def test_render_and_detect(addon, housing, tmp_path):
    ops = bpy.ops.uw_stereo
    rig = example_rig(housing).scaled(SCALE)
    rig_file = rig.save_json(tmp_path / "rig.json")
    s = bpy.context.scene.uw_stereo
    assert ops.load_rig(filepath=str(rig_file)) == {'FINISHED'}
    assert ops.build_rig() == {'FINISHED'}
    s.target_spec = BOARD
    assert ops.add_target() == {'FINISHED'}
    s.pose_count, s.depth_near, s.depth_far, s.seed, s.max_tilt_deg = 2, 0.7, 1.2, 3, 25.0
    assert ops.generate_poses() == {'FINISHED'}
    s.samples = 32
    s.output_dir = str(tmp_path / "set")
    assert ops.render_set() == {'FINISHED'}

    gt = json.loads((tmp_path / "set" / "ground_truth.json").read_text())
    target = import_module("uw_stereo_addon.targets").parse_target(gt["target"]["spec"])
    errors = []
    for image in gt["images"]:
        for side in ("left", "right"):
            found = detect(tmp_path / "set" / side / image["name"], target)
            assert found is not None, f"{side}/{image['name']}: board not detected"
            errors.append(corner_errors(found, np.array(image[f"pixels_{side}"])))
    errors = np.concatenate(errors)
    rms = float(np.sqrt(np.mean(errors**2)))
    assert rms <= 0.1 and errors.max() <= 0.3, (housing, rms, errors.max())
