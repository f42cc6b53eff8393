"""The rig frame (OpenCV: x right, y down, z forward) in Blender's Z-up world: one documented
transform (rig_builder.world_from_rig) on "UW Rig", the rig looking along +Y with Z up."""

import json
from pathlib import Path

import numpy as np
from conftest import bpy, core, extension

names = extension("names")
SAMPLE_RIG = Path(__file__).resolve().parents[2] / "sample_projects" / "flat_port_pair" / "rig.json"


def test_the_rig_looks_along_plus_y_with_z_up(addon):
    builder, reader = extension("rig_builder"), extension("rig_reader")
    assert bpy.ops.uw_stereo.load_rig(filepath=str(SAMPLE_RIG), replace_existing=True) == {'FINISHED'}
    assert bpy.ops.uw_stereo.build_rig() == {'FINISHED'}
    bpy.context.view_layer.update()
    units = bpy.context.scene.unit_settings
    assert units.system == 'METRIC' and units.scale_length == 1.0
    W = builder.world_from_rig()
    np.testing.assert_allclose(W[:3, :3] @ W[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(W[:3, :3]) == 1.0
    root = bpy.data.objects[names.RIG_ROOT]
    np.testing.assert_allclose(np.array(root.matrix_world), W, atol=1e-7)

    origin = np.array(root.matrix_world.translation)
    frame = np.array(bpy.data.objects[names.LEFT_FRAME].matrix_world)
    ahead = frame @ [0.0, 0.0, 2.0, 1.0]  # 2 m in front of the left camera, rig frame
    np.testing.assert_allclose(ahead[:3], origin + [0.0, 2.0, 0.0], atol=1e-6)
    cam = np.array(bpy.data.objects[names.LEFT_CAMERA].matrix_world)
    np.testing.assert_allclose(-cam[:3, 2], [0.0, 1.0, 0.0], atol=1e-6)  # Blender cameras look down -z
    np.testing.assert_allclose(cam[:3, 1], [0.0, 0.0, 1.0], atol=1e-6)  # ... with +y up
    np.testing.assert_allclose(cam[:3, 0], [1.0, 0.0, 0.0], atol=1e-6)

    rig = core().StereoRig.from_dict(json.loads(bpy.data.texts[names.RIG_TEXT].as_string()))
    back, diffs = reader.read_rig(root)
    assert diffs == [] and back.to_dict() == rig.to_dict()

    root.location = (3.0, -1.0, 0.5)  # moved and turned by hand: the same rig
    root.rotation_euler.z += 0.7
    bpy.context.view_layer.update()
    back, diffs = reader.read_rig(root)
    assert diffs == [] and back.to_dict() == rig.to_dict()
