"""The Reconstruct step in Blender: the active imported pair -> a surface mesh in the left camera's
frame, equal to the core's PLY; the panel in every state; the errors."""

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, bpy, core, extension
from test_extension import _draw

StereoRig, Specimens, read_ply = core().StereoRig, core("imaging.specimens").Specimens, core("io.ply").read_ply
names = extension("names")
SURFACE = names.surface("specimens", "0000.png")  # the first pair's surface

SAMPLE = REPO / "sample_projects" / "flat_port_pair"


def test_reconstruct_the_active_pair(addon, tmp_path):
    s = bpy.context.scene.uw_stereo
    panel = bpy.types.UWSTEREO_PT_reconstruct
    assert ("label", "Calibrate or load a rig first", 'INFO') in _draw(panel)
    rig = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])
    rig_file = rig.save_json(tmp_path / "rig.json")
    bpy.ops.uw_stereo.load_rig(filepath=str(rig_file))
    bpy.ops.uw_stereo.build_rig()
    assert ("label", "Import a stereo set first", 'INFO') in _draw(panel)
    assert not bpy.ops.uw_stereo.reconstruct.poll()
    s.import_mode, s.import_folder = 'FOLDERS', str(SAMPLE / "specimens")
    bpy.ops.uw_stereo.import_set()
    s.reconstruct_near, s.reconstruct_far, s.reconstruct_dir = 0.6, 1.2, str(tmp_path / "surfaces")
    assert any(e[0] == "operator" and e[1] == "uw_stereo.reconstruct" for e in _draw(panel))
    scratch = set(Path(tempfile.gettempdir()).glob("uw_stereo_*"))
    assert bpy.ops.uw_stereo.reconstruct() == {'FINISHED'}
    assert set(Path(tempfile.gettempdir()).glob("uw_stereo_*")) == scratch  # the private rig copy is gone
    obj = bpy.data.objects[SURFACE]
    assert obj.parent is not None and obj.parent.name == names.LEFT_FRAME
    vertices, faces, sigma = read_ply(tmp_path / "surfaces" / "specimens" / "0000.ply", sigma=True)
    co = np.array([v.co for v in obj.data.vertices])
    assert len(co) == len(vertices) > 5000 and len(obj.data.polygons) == len(faces)
    assert np.allclose(co, vertices, atol=1e-6)
    # the refined surface's sigmas: a float attribute and the active colour attribute (the ramp)
    shown = np.zeros(len(co), np.float32)
    obj.data.attributes["sigma_mm"].data.foreach_get("value", shown)
    assert np.isfinite(sigma).mean() > 0.97
    assert np.allclose(shown, sigma * 1e3, atol=1e-4, equal_nan=True)
    colours = np.zeros(4 * len(co), np.float32)
    obj.data.color_attributes.active_color.data.foreach_get("color", colours)
    rgb = colours.reshape(-1, 4)[:, :3]
    assert obj.data.color_attributes.active_color.name == "sigma_colour"
    assert np.allclose(rgb[~np.isfinite(sigma)], 0.3) and np.ptp(rgb[np.isfinite(sigma)], axis=0).max() > 0.05
    # again: refused at once without Replace Existing (the file exists), then replaced with it
    try:
        bpy.ops.uw_stereo.reconstruct()
        raise AssertionError("an existing surface was replaced without overwrite")
    except RuntimeError as e:
        assert "tick Replace Existing" in str(e)
    s.reconstruct_overwrite = True
    assert ("prop", "reconstruct_overwrite") in _draw(panel)
    assert bpy.ops.uw_stereo.reconstruct() == {'FINISHED'}
    assert len([m for m in bpy.data.meshes if m.name.startswith(SURFACE)]) == 1  # no orphans
    assert len([o for o in bpy.data.objects if o.name.startswith(SURFACE)]) == 1


def test_reconstruct_the_set_in_one_model(addon, tmp_path):
    s = bpy.context.scene.uw_stereo
    rig = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])
    bpy.ops.uw_stereo.load_rig(filepath=str(rig.save_json(tmp_path / "rig.json")))
    bpy.ops.uw_stereo.build_rig()
    assert not bpy.ops.uw_stereo.reconstruct_set.poll()  # nothing imported
    s.import_mode, s.import_folder = 'FOLDERS', str(SAMPLE / "specimens")
    bpy.ops.uw_stereo.import_set()
    s.reconstruct_near, s.reconstruct_far, s.reconstruct_dir = 0.6, 1.2, str(tmp_path / "out")
    assert bpy.ops.uw_stereo.reconstruct_set() == {'FINISHED'}
    obj = bpy.data.objects[names.model("specimens")]
    assert len(obj.data.vertices) > 1000 and obj.parent.name == names.LEFT_FRAME
    poses = json.loads((tmp_path / "out" / "model_specimens" / "poses.json").read_text())
    assert len(poses["left_from_reference"]) == 4
    s.import_mode = 'INDEX'
    try:
        bpy.ops.uw_stereo.reconstruct_set()
        raise AssertionError("a set from two folders by index was accepted")
    except RuntimeError as e:
        assert "imported as one folder" in str(e)


def test_reconstruct_refuses_a_reversed_range(addon, tmp_path):
    s = bpy.context.scene.uw_stereo
    bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE / "rig.json"))
    s.import_mode, s.import_folder = 'FOLDERS', str(SAMPLE / "specimens")
    bpy.ops.uw_stereo.import_set()
    s.reconstruct_near, s.reconstruct_far, s.reconstruct_dir = 2.0, 1.0, str(tmp_path)
    try:
        bpy.ops.uw_stereo.reconstruct()
        raise AssertionError("a reversed range was accepted")
    except RuntimeError as e:
        assert "must be less than Far" in str(e)
    s.reconstruct_near, s.reconstruct_far, s.reconstruct_dir = 0.6, 1.2, "//surfaces"  # and the file never saved
    for op in (bpy.ops.uw_stereo.reconstruct, bpy.ops.uw_stereo.reconstruct_set):
        try:
            op()
            raise AssertionError("a folder relative to an unsaved .blend was accepted")
        except RuntimeError as e:
            assert "Save the .blend first" in str(e)


def test_resume_a_saved_file_and_measure_on_the_surface(addon, tmp_path):
    """Saved after import and calibration, reopened, reconstructed: a base plane on the plate around
    a 40 mm dome and the dome's height measured on the recovered mesh (its vertices)."""
    s = bpy.context.scene.uw_stereo
    gt = json.loads((SAMPLE / "specimens" / "ground_truth.json").read_text())
    bpy.ops.uw_stereo.load_rig(filepath=str(StereoRig.from_dict(gt["rig"]).save_json(tmp_path / "rig.json")))
    bpy.ops.uw_stereo.build_rig()
    s.import_mode, s.import_folder = 'FOLDERS', str(SAMPLE / "specimens")
    bpy.ops.uw_stereo.import_set()
    s.reconstruct_near, s.reconstruct_far, s.reconstruct_dir = 0.6, 1.2, "//surfaces"
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "midway.blend"))
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "midway.blend"))
    s = bpy.context.scene.uw_stereo  # the reopened file's settings
    assert len(s.pairs) == 4 and s.reconstruct_dir == "//surfaces"
    assert bpy.ops.uw_stereo.reconstruct() == {'FINISHED'}
    assert (tmp_path / "surfaces" / "specimens" / "0000.ply").is_file()
    obj = bpy.data.objects[SURFACE]
    pose = gt["images"][0]["left_from_target"]
    X = (np.array([v.co for v in obj.data.vertices]) - pose["t_m"]) @ np.array(pose["R"])  # target frame
    plate = Specimens()
    x, y, height, radius = plate.domes[2]
    r = np.hypot(X[:, 0] - x, X[:, 1] - y)
    clear = np.all([np.hypot(X[:, 0] - sx, X[:, 1] - sy) > sr + 0.005 for sx, sy, _, sr in plate.cones + plate.domes],
                   axis=0)  # on the plate, off every specimen
    bpy.context.view_layer.objects.active = obj
    for v, ri, free in zip(obj.data.vertices, r, clear):
        v.select = bool(free and ri < radius + 0.025)
    assert bpy.ops.uw_stereo.model_plane() == {'FINISHED'}
    assert s.measurements[-1].value_mm < 1.0  # the plate's RMS around its plane, mm
    for v, ri in zip(obj.data.vertices, r):
        v.select = bool(ri < 0.004)
    assert bpy.ops.uw_stereo.model_heights() == {'FINISHED'}
    assert s.measurements[-1].value_mm == pytest.approx(height * 1e3, abs=2.0)
