"""Sidebar panel of the scene's stereo rig."""

import bpy

from ..operators.rig_store import load_stored_rig, stored_rig_text
from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.geometry.rig import describe_camera
from .groups import IMAGES_AND_RIG
from .sidebar import SidebarPanel


class UWSTEREO_PT_rig(SidebarPanel, bpy.types.Panel):
    bl_label = "Rig"
    bl_idname = "UWSTEREO_PT_rig"
    bl_parent_id = IMAGES_AND_RIG

    def draw(self, context):
        layout = self.layout
        settings = context.scene.uw_stereo
        layout.operator("uw_stereo.load_rig", icon='FILE_FOLDER')
        if stored_rig_text(context.scene) is None:
            layout.label(text="No rig in this scene", icon='INFO')
            return
        try:
            rig = load_stored_rig(context.scene)
        except UWStereoError as e:
            layout.label(text=str(e), icon='ERROR')
            return
        box = layout.box()
        box.label(text=f"Baseline {rig.baseline_m * 1e3:.1f} mm")
        for name, cam in (("left", rig.left), ("right", rig.right)):
            for part in describe_camera(name, cam).split("; "):
                box.label(text=part)
        layout.operator("uw_stereo.export_rig", icon='EXPORT')
        col = layout.column(align=True)
        col.prop(settings, "table_distances")
        col.prop(settings, "reference_distance")
        col.operator("uw_stereo.refraction_report", icon='TEXT')


classes = (UWSTEREO_PT_rig,)
