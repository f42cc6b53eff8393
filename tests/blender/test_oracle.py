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
from conftest import bpy, core

examples = core("geometry.examples")
HOUSINGS, example_rig = examples.HOUSINGS, examples.example_rig
#: every housing type: the flat examples, a decentred dome, a shared tank wall (issue 15)
ALL_HOUSINGS = sorted(HOUSINGS) + sorted(examples.DOME_HOUSINGS) + sorted(examples.INTERFACES)
detect, parse_target = core("imaging.detection").detect, core("imaging.targets").parse_target

SCALE = 0.5
BOARD = "chessboard:9x6:40"


@pytest.mark.parametrize("housing", ALL_HOUSINGS)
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
    target = parse_target(gt["target"]["spec"])
    errors = []
    for image in gt["images"]:
        for side in ("left", "right"):
            found = detect(cv2.imread(str(tmp_path / "set" / side / image["name"]), cv2.IMREAD_GRAYSCALE), target)
            assert found.found, f"{side}/{image['name']}: board not detected"
            # in the target's own point order: detect() must get the board's orientation right
            errors.append(np.linalg.norm(found.pixels - np.array(image[f"pixels_{side}"])[found.ids], axis=1))
    errors = np.concatenate(errors)
    rms = float(np.sqrt(np.mean(errors**2)))
    assert rms <= 0.1 and errors.max() <= 0.3, (housing, rms, errors.max())
