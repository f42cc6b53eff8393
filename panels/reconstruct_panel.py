"""Sidebar panel "Reconstruct": the dense surface of an imported pair, or all pairs in one model."""

import bpy

from .groups import RECONSTRUCT_AND_MEASURE
from .sidebar import SidebarPanel


class UWSTEREO_PT_reconstruct(SidebarPanel, bpy.types.Panel):
    bl_label = "Reconstruct"
    bl_idname = "UWSTEREO_PT_reconstruct"
    bl_parent_id = RECONSTRUCT_AND_MEASURE

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        if s.pairs and 0 <= s.active_pair < len(s.pairs):
            layout.label(text=f"Pair: {s.pairs[s.active_pair].name} (choose it in Import)", icon='IMAGE_DATA')
        row = layout.row(align=True)
        row.prop(s, "reconstruct_near")
        row.prop(s, "reconstruct_far")
        col = layout.column(align=True)
        col.prop(s, "reconstruct_step")
        col.prop(s, "reconstruct_dir")
        col.prop(s, "reconstruct_overwrite")
        layout.operator("uw_stereo.reconstruct", icon='MESH_GRID')
        layout.operator("uw_stereo.reconstruct_set", icon='POINTCLOUD_DATA')
        if s.rig_text not in bpy.data.texts:
            layout.label(text="Calibrate or load a rig first", icon='INFO')
        elif not s.pairs:
            layout.label(text="Import a stereo set first", icon='INFO')


classes = (UWSTEREO_PT_reconstruct,)
