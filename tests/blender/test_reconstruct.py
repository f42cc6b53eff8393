"""The Reconstruct step in Blender: the active imported pair -> a surface mesh in the left camera's
frame, equal to the core's PLY; the panel in every state; the errors."""

import json

import numpy as np

from conftest import REPO, bpy
from test_extension import _draw
from uw_stereo_addon.reconstruction import read_ply
from uw_stereo_addon.rig import StereoRig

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
    assert bpy.ops.uw_stereo.reconstruct() == {'FINISHED'}
    obj = bpy.data.objects["UW Surface 0000"]
    assert obj.parent is not None and obj.parent.name == "UW Left Frame"
    vertices, faces = read_ply(tmp_path / "surfaces" / "0000.ply")
    co = np.array([v.co for v in obj.data.vertices])
    assert len(co) == len(vertices) > 5000 and len(obj.data.polygons) == len(faces)
    assert np.allclose(co, vertices, atol=1e-6)
    # again: refused without overwrite (the file exists), then replaced with it
    try:
        bpy.ops.uw_stereo.reconstruct()
        raise AssertionError("an existing surface was replaced without overwrite")
    except RuntimeError as e:
        assert "already exists" in str(e)
    assert bpy.ops.uw_stereo.reconstruct(overwrite=True) == {'FINISHED'}
    assert len([o for o in bpy.data.objects if o.name.startswith("UW Surface 0000")]) == 1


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
