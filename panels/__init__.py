"""UI drawing only: the "UW Stereo" tab of the 3D View sidebar: three top-level panels (groups.py) and
the other panels as their sub-panels, registered after them in the order they are shown."""

import bpy

from . import (
    calibrate_panel,
    correct_panel,
    groups,
    import_panel,
    measure_panel,
    plan_panel,
    reconstruct_panel,
    render_panel,
    rig_panel,
    survey_panel,
)

# parents first (a sub-panel's bl_parent_id must be registered), then each parent's sub-panels in order
classes = (groups.classes
           + import_panel.classes + rig_panel.classes + calibrate_panel.classes
           + correct_panel.classes + reconstruct_panel.classes + measure_panel.classes + survey_panel.classes
           + render_panel.classes + plan_panel.classes)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
