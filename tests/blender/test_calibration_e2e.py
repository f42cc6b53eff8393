"""Calibration end to end on Cycles renders: an in-air and an underwater stereo set of the same
cameras (rendered here, small), then `python -m uw_stereo_addon calibrate` as a user runs it.
Accuracy at full resolution is the benchmarks' business; this checks that the pipeline runs on real
image files and writes a complete, honest report, and that bad input gets clear errors."""

import json
import subprocess
import sys

import cv2
import pytest
from conftest import REPO, bpy, core, extension

StereoRig, example_rig = core().StereoRig, core("geometry.examples").example_rig
names = extension("names")


def render(tmp_path, housing, name, depth, tilt):
    bpy.ops.wm.read_homefile(use_empty=True)
    rig_file = example_rig(housing).scaled(0.4).save_json(tmp_path / f"{name}.json")
    ops, s = bpy.ops.uw_stereo, bpy.context.scene.uw_stereo
    ops.load_rig(filepath=str(rig_file))
    ops.build_rig()
    s.target_spec = "chessboard:9x6:40"
    ops.add_target()
    s.pose_count, (s.depth_near, s.depth_far), s.max_tilt_deg, s.seed = 8, depth, tilt, 1
    ops.generate_poses()
    s.samples, s.output_dir = 8, str(tmp_path / name)
    assert ops.render_set() == {'FINISHED'}
    return tmp_path / name


def cli(*args):
    return subprocess.run([sys.executable, "-m", "uw_stereo_addon", *map(str, args)], cwd=REPO,
                          check=False, capture_output=True, text=True)


def test_calibrate_rendered_sets(addon, tmp_path):
    air = render(tmp_path, "air", "air", (0.5, 1.0), 45.0)
    water = render(tmp_path, "thick_far", "water", (0.8, 2.0), 40.0)
    args = ["calibrate", "--air", air, "--water", water, "--target", "chessboard:9x6:40",
            "--glass-thickness-mm", 30, 30, "--n-glass", 1.517, 1.517, "--n-water", 1.34375,
            "--out", tmp_path / "cal"]
    out = cli(*args)
    assert out.returncode == 0, out.stderr
    assert "left port: d =" in out.stdout
    rig = StereoRig.load_json(tmp_path / "cal" / "rig.json")
    assert rig.left.port is not None and rig.baseline_m == pytest.approx(0.25, abs=0.002)
    report = json.loads((tmp_path / "cal" / "report.json").read_text())
    assert report["underwater"]["rms_px"] < 0.2
    assert len(report["per_view"]) == 8
    ratio = report["baseline_pinhole"]["water_air_focal_ratio"]
    assert 1.30 < ratio[0] < 1.40  # ~ n_water, as [2] reports (docs/references.md)
    b = report["board_reconstruction"]
    assert b["in air unchanged (b)"]["mean_mm"] > 5 * b["refractive"]["mean_mm"]
    for name in ("report.md", "coverage_left.png", "residuals_right.png", "rig_opencv.yaml"):
        assert (tmp_path / "cal" / name).is_file(), name
    again = cli(*args)  # nothing is replaced silently
    assert again.returncode == 2 and "already exists" in again.stderr
    # bad input: a missing set, a board that is never found
    missing = cli(*[a if a != water else tmp_path / "nowhere" for a in args[:-1]], tmp_path / "cal2")
    assert missing.returncode == 2 and "nowhere" in missing.stderr and "Traceback" not in missing.stderr
    wrong = cli(*[a if a != "chessboard:9x6:40" else "chessboard:7x5:40" for a in args[:-1]], tmp_path / "cal3")
    assert wrong.returncode == 2 and "found in none" in wrong.stderr, wrong.stderr

    # the operator (headless) runs the same calibration and stores the rig: identical numbers
    s = bpy.context.scene.uw_stereo
    s.air_set, s.water_set, s.target_spec = str(air), str(water), "chessboard:9x6:40"
    s.glass_thickness_mm, s.n_glass = (30.0, 30.0), (1.517, 1.517)
    s.n_water = 1.34375  # exact in Blender's float32, so both paths get the same input
    s.calibration_dir = str(tmp_path / "cal_op")
    with pytest.raises(RuntimeError, match="already holds a rig"):
        bpy.ops.uw_stereo.calibrate()
    assert bpy.ops.uw_stereo.calibrate(overwrite=True) == {'FINISHED'}
    stored = StereoRig.from_dict(json.loads(bpy.data.texts[names.RIG_TEXT].as_string()))
    assert stored.to_dict()["left"] == rig.to_dict()["left"] and stored.to_dict()["right"] == rig.to_dict()["right"]
    assert "Calibration report" in bpy.data.texts[names.CALIBRATION_TEXT].as_string()

    # correction of the underwater set with the calibrated rig: the operator and the CLI agree
    s.corrected_dir = str(tmp_path / "rectified_op")
    s.correct_near, s.correct_far = 2.0, 1.0
    with pytest.raises(RuntimeError, match="Near .* must be less than Far"):
        bpy.ops.uw_stereo.correct()
    s.correct_near, s.correct_far = 0.5, 4.0
    assert bpy.ops.uw_stereo.correct() == {'FINISHED'}
    assert sorted(p.name for p in (tmp_path / "rectified_op" / "left").iterdir()) == sorted(
        p.name for p in (water / "left").iterdir())
    preview = cv2.imread(str(tmp_path / "rectified_op" / "preview.png"))  # the figure of both images, with axes
    assert tuple(bpy.data.images[names.PREVIEW_IMAGE].size) == (preview.shape[1], preview.shape[0])
    stored = json.loads(bpy.data.texts[names.RECTIFICATION_TEXT].as_string())
    out = cli("correct", "--rig", tmp_path / "cal" / "rig.json", "--set", water, "--range", 0.5, 4,
              "--out", tmp_path / "rectified_cli")
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "rectified_cli" / "rectification.json").read_text()) == stored
    with pytest.raises(RuntimeError, match="already exists"):
        bpy.ops.uw_stereo.correct()
