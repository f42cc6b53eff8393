"""Sidebar panel "Correct": underwater images -> rectified virtual in-air images."""

import bpy

from ..operators.names import PREVIEW_IMAGE
from .groups import RECONSTRUCT_AND_MEASURE
from .sidebar import SidebarPanel


class UWSTEREO_PT_correct(SidebarPanel, bpy.types.Panel):
    bl_label = "Correct"
    bl_idname = "UWSTEREO_PT_correct"
    bl_parent_id = RECONSTRUCT_AND_MEASURE

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        col = layout.column(align=True)
        col.prop(s, "correct_set")
        col.prop(s, "correct_pair")
        row = layout.row(align=True)
        row.prop(s, "correct_near")
        row.prop(s, "correct_far")
        col = layout.column(align=True)
        col.prop(s, "correct_centre")
        col.prop(s, "correct_alpha")
        col.prop(s, "corrected_dir")
        layout.operator("uw_stereo.correct", icon='IMAGE_DATA')
        if s.rig_text not in bpy.data.texts:
            layout.label(text="Calibrate or load a rig first", icon='INFO')
        elif not (s.correct_set or s.water_set):
            layout.label(text="Choose the underwater images", icon='INFO')
        if PREVIEW_IMAGE in bpy.data.images:
            layout.label(text=f"Preview: image '{PREVIEW_IMAGE}'", icon='IMAGE')


classes = (UWSTEREO_PT_correct,)
