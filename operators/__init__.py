"""The bpy layer: scene settings, operators and the bridge between Blender data and the core."""

import bpy

from . import (
    calibrate_ops,
    click_tool,
    correct_ops,
    dataset_ops,
    import_ops,
    measure_ops,
    model_ops,
    overlay,
    plan_ops,
    preferences,
    properties,
    reconstruct_ops,
    rig_ops,
    scene_ops,
    survey_ops,
)

classes = (properties.classes + import_ops.classes + rig_ops.classes + scene_ops.classes + calibrate_ops.classes + correct_ops.classes
           + reconstruct_ops.classes + measure_ops.classes + dataset_ops.classes + model_ops.classes + plan_ops.classes + survey_ops.classes + click_tool.classes
           + preferences.classes)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    properties.register_scene_settings()
    overlay.register()
    preferences.register()


def unregister():
    preferences.unregister()
    overlay.unregister()
    properties.unregister_scene_settings()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
