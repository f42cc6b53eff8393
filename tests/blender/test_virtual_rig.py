"""The virtual housing rig and synthetic renders: exact read-back, parenting, refusals, deterministic
renders that survive save and reopen, ground truth, and the panel in every state."""

import json

import cv2
import numpy as np
import pytest
from conftest import bpy, core, extension
from mathutils import Vector
from test_extension import _draw

PinholeCamera, RefractiveCamera, StereoRig = core().PinholeCamera, core().RefractiveCamera, core().StereoRig
HOUSINGS, example_rig = core("geometry.examples").HOUSINGS, core("geometry.examples").example_rig
names = extension("names")


def reader():
    return extension("rig_reader")


def load_and_build(rig, tmp_path):
    path = rig.save_json(tmp_path / "rig.json", overwrite=True)
    assert bpy.ops.uw_stereo.load_rig(filepath=str(path), replace_existing=True) == {'FINISHED'}
    assert bpy.ops.uw_stereo.build_rig() == {'FINISHED'}


@pytest.mark.parametrize("housing", sorted(HOUSINGS))
def test_read_back_is_exact(addon, housing, tmp_path):
    rig = example_rig(housing)
    load_and_build(rig, tmp_path)
    back, diffs = reader().read_rig(bpy.data.objects[names.RIG_ROOT])
    assert diffs == []
    assert back.to_dict() == rig.to_dict()  # the exact doubles, i.e. far better than 1e-9
    # what Blender itself renders with (float32) agrees too
    scene_only, _ = reader().read_rig_from_blender_data(bpy.data.objects[names.RIG_ROOT])
    for a, b in ((rig.left, scene_only.left), (rig.right, scene_only.right)):
        np.testing.assert_allclose(b.pinhole.K, a.pinhole.K, rtol=1e-6)
        if a.port is not None:
            np.testing.assert_allclose(b.port.normal, a.port.normal, atol=1e-6)
            assert b.port.interface_distance_m == pytest.approx(a.port.interface_distance_m, abs=1e-7)
            assert b.port.glass_thickness_m == pytest.approx(a.port.glass_thickness_m, abs=1e-7)
            assert b.port.n_water == pytest.approx(a.port.n_water, rel=1e-6)
    np.testing.assert_allclose(scene_only.T, rig.T, atol=1e-7)


@pytest.mark.parametrize("housing", ["dome", "tank"])
def test_dome_and_tank_read_back_and_edits(addon, housing, tmp_path):
    """A dome rig and a tank rig (issue 15) read back exactly; moving a dome's caps together moves its
    decentring; moving one cap alone, or the right tank glass off the shared plane, is named."""
    rig = example_rig(housing)
    load_and_build(rig, tmp_path)
    root = bpy.data.objects[names.RIG_ROOT]
    back, diffs = reader().read_rig(root)
    assert diffs == [] and back.to_dict() == rig.to_dict()
    if housing == "dome":
        for part in ("Inner", "Outer"):
            bpy.data.objects[names.port("Left", part)].location.z += 0.001  # the dome 1 mm farther
        moved, diffs = reader().read_rig(root)
        assert moved.left.port.centre_m[2] == pytest.approx(rig.left.port.centre_m[2] + 0.001, abs=1e-6)
        assert any("centre_m" in d for d in diffs)
        bpy.data.objects[names.port("Left", "Outer")].location.z += 0.001  # the caps no longer concentric
        with pytest.raises(RuntimeError, match="concentric"):
            bpy.ops.uw_stereo.rig_from_scene()
    else:
        assert back.interface is not None and back.right.port.equals(rig.right.port)
        bpy.data.objects[names.port("Right", "Inner")].location.z += 0.002
        assert any("shared interface's plane" in d for d in reader().read_rig(root)[1])


def test_moving_the_rig_moves_everything_and_edits_are_read_back(addon, tmp_path):
    rig = example_rig("tilted")
    load_and_build(rig, tmp_path)
    root = bpy.data.objects[names.RIG_ROOT]
    before = {o.name: np.array(o.matrix_world) for o in bpy.data.collections[names.RIG_COLLECTION].all_objects}
    root.location = (1.0, -2.0, 0.5)
    root.rotation_euler = (0.3, 0.0, 1.0)
    bpy.context.view_layer.update()
    for name, M in before.items():
        if name != names.RIG_ROOT:
            assert not np.allclose(np.array(bpy.data.objects[name].matrix_world), M), name
    assert reader().read_rig(root)[1] == []  # relative geometry unchanged
    bpy.data.objects[names.RIGHT_FRAME].location.x += 0.02  # the user widens the baseline by 20 mm
    assert bpy.ops.uw_stereo.rig_from_scene() == {'FINISHED'}
    stored = StereoRig.from_dict(json.loads(bpy.data.texts[names.RIG_TEXT].as_string()))
    centre = -rig.R.T @ rig.T + [0.02, 0.0, 0.0]  # right camera centre in the left frame, moved
    assert stored.baseline_m == pytest.approx(np.linalg.norm(centre), abs=1e-6)
    np.testing.assert_allclose(stored.R, rig.R, atol=1e-6)


def test_edits_a_rig_cannot_describe_are_refused(addon, tmp_path):
    load_and_build(example_rig("tilted"), tmp_path)
    root = bpy.data.objects[names.RIG_ROOT]
    bpy.data.objects[names.LEFT_CAMERA].location.x += 0.01  # the camera leaves its port behind
    with pytest.raises(RuntimeError, match="moved inside its frame"):
        bpy.ops.uw_stereo.rig_from_scene()
    bpy.data.objects[names.LEFT_CAMERA].location.x -= 0.01
    bpy.data.objects[names.port("Right", "Outer")].rotation_euler.x += 0.05  # a wedge
    with pytest.raises(RuntimeError, match="no longer parallel"):
        bpy.ops.uw_stereo.rig_from_scene()
    bpy.data.objects[names.port("Right", "Outer")].rotation_euler.x -= 0.05
    assert reader().read_rig(root)[1] == []


def test_targets_follow_the_left_frame(addon, tmp_path):
    """Poses are relative to the left camera: moving its frame (with the rest of the rig) keeps them."""
    load_and_build(example_rig("thin_close").scaled(0.1), tmp_path)
    for side in ("Left", "Right"):  # both frames by the same offset: the same rig, elsewhere
        bpy.data.objects[names.frame(side)].location += Vector((0.1, 0.2, -0.3))
    bpy.ops.uw_stereo.add_target()
    assert bpy.ops.uw_stereo.generate_poses() == {'FINISHED'}
    assert reader().read_rig(bpy.data.objects[names.RIG_ROOT])[1] == []
    pose = json.loads(bpy.data.texts[names.POSES_TEXT].as_string())["poses"][0]
    bpy.context.view_layer.update()
    cam = np.array(bpy.data.objects[names.LEFT_FRAME].matrix_world)
    target = np.array(bpy.data.objects[names.TARGET].matrix_world)
    left_from_target = np.linalg.inv(cam) @ target
    np.testing.assert_allclose(left_from_target[:3, :3], pose["R"], atol=1e-6)
    np.testing.assert_allclose(left_from_target[:3, 3], pose["t_m"], atol=1e-6)


def test_skew_is_refused_and_nothing_is_built(addon, tmp_path):
    rig = example_rig("thin_close")
    K = rig.left.pinhole.K.copy()
    K[0, 1] = 0.8
    skewed = StereoRig(left=RefractiveCamera(pinhole=PinholeCamera(K=K, image_size=(1600, 1200)), port=rig.left.port),
                       right=rig.right, R=rig.R, T=rig.T)
    path = skewed.save_json(tmp_path / "skew.json")
    bpy.ops.uw_stereo.load_rig(filepath=str(path))
    with pytest.raises(RuntimeError, match="skew"):
        bpy.ops.uw_stereo.build_rig()
    assert names.RIG_COLLECTION not in bpy.data.collections and names.RIG_ROOT not in bpy.data.objects


def test_existing_rig_is_not_replaced_silently(addon, tmp_path):
    load_and_build(example_rig("thin_close"), tmp_path)
    with pytest.raises(RuntimeError, match="already has"):
        bpy.ops.uw_stereo.build_rig()
    assert bpy.ops.uw_stereo.build_rig(replace_existing=True) == {'FINISHED'}
    assert not [o.name for o in bpy.data.objects if "." in o.name]  # no "UW Rig.001" duplicates
    # an object of the user's that happens to have one of our names is never deleted
    bpy.ops.wm.read_homefile(use_empty=True)
    mine = bpy.data.objects.new(names.WATER, None)
    bpy.context.scene.collection.objects.link(mine)
    bpy.ops.uw_stereo.load_rig(filepath=str(tmp_path / "rig.json"))
    with pytest.raises(RuntimeError, match=names.WATER):
        bpy.ops.uw_stereo.build_rig(replace_existing=True)
    assert bpy.data.objects[names.WATER] == mine and names.RIG_ROOT not in bpy.data.objects
    # and with a rig present, the refusal comes before anything is deleted
    bpy.ops.wm.read_homefile(use_empty=True)
    load_and_build(example_rig("thin_close"), tmp_path)
    stray = bpy.data.objects[names.LEFT_CAMERA]
    bpy.data.collections[names.RIG_COLLECTION].objects.unlink(stray)
    bpy.context.scene.collection.objects.link(stray)
    with pytest.raises(RuntimeError, match=names.LEFT_CAMERA):
        bpy.ops.uw_stereo.build_rig(replace_existing=True)
    assert names.RIG_ROOT in bpy.data.objects and names.port("Right", "Outer") in bpy.data.objects


def render_small_set(tmp_path, name, *, housing="tilted", poses=2):
    s = bpy.context.scene.uw_stereo
    if names.RIG_ROOT not in bpy.data.objects:
        load_and_build(example_rig(housing).scaled(0.1), tmp_path)
        s.target_spec = "chessboard:9x6:40"
        assert bpy.ops.uw_stereo.add_target() == {'FINISHED'}
        s.pose_count, s.depth_near, s.depth_far, s.seed = poses, 1.0, 2.0, 5
        assert bpy.ops.uw_stereo.generate_poses() == {'FINISHED'}
        s.samples = 4
    s.output_dir = str(tmp_path / name)
    assert bpy.ops.uw_stereo.render_set() == {'FINISHED'}
    return tmp_path / name


def images(folder):
    return {p.relative_to(folder).as_posix(): cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            for p in sorted(folder.glob("*/*.png"))}


def test_renders_are_deterministic_and_survive_save_and_reopen(addon, tmp_path):
    first = render_small_set(tmp_path, "a")
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    s = bpy.context.scene.uw_stereo
    assert s.pose_count == 2 and s.samples == 4 and names.TARGET in bpy.data.objects
    again = render_small_set(tmp_path, "b")
    a, b = images(first), images(again)
    assert list(a) == ["left/0000.png", "left/0001.png", "right/0000.png", "right/0001.png"]
    for key in a:
        assert a[key].shape == (120, 160, 3)
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    gt_a = json.loads((first / "ground_truth.json").read_text())
    gt_b = json.loads((again / "ground_truth.json").read_text())
    assert gt_a["images"] == gt_b["images"]
    assert gt_a["rig"] == example_rig("tilted").scaled(0.1).to_dict()
    assert len(gt_a["images"][0]["points_left_m"]) == 54
    assert a["left/0000.png"][0, 0].tolist() == [0, 0, 0]  # black water, white board
    assert a["left/0000.png"].max() == 255


def test_render_refuses_to_overwrite(addon, tmp_path):
    folder = render_small_set(tmp_path, "set", poses=1)
    (folder / "left" / "0000.png").write_bytes(b"user's own file")
    with pytest.raises(RuntimeError, match="already exist"):
        bpy.ops.uw_stereo.render_set()
    assert (folder / "left" / "0000.png").read_bytes() == b"user's own file"
    assert bpy.ops.uw_stereo.render_set(overwrite=True) == {'FINISHED'}
    assert cv2.imread(str(folder / "left" / "0000.png")) is not None
    assert not list(folder.glob("*/.*"))  # no temporary files left behind


def test_render_panel_draws_in_every_state(addon, tmp_path):
    panel = bpy.types.UWSTEREO_PT_render
    assert ("label", "Build the virtual rig from the scene's rig", 'INFO') in _draw(panel)
    load_and_build(example_rig("air").scaled(0.1), tmp_path)
    assert ("operator", "uw_stereo.add_target") in _draw(panel)
    bpy.ops.uw_stereo.add_target()
    assert ("operator", "uw_stereo.generate_poses") in _draw(panel)
    bpy.ops.uw_stereo.generate_poses()
    assert ("operator", "uw_stereo.render_set") in _draw(panel)
