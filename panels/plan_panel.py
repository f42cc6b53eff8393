"""Sidebar panel "Plan": the predicted precision of the virtual rig, shown as slices in the viewport."""

import bpy

from ..operators.names import RIG_ROOT
from .groups import SIMULATE_AND_PLAN
from .sidebar import SidebarPanel


class UWSTEREO_PT_plan(SidebarPanel, bpy.types.Panel):
    bl_label = "Plan"
    bl_idname = "UWSTEREO_PT_plan"
    bl_parent_id = SIMULATE_AND_PLAN

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        if RIG_ROOT not in bpy.data.objects:
            layout.label(text="Build the virtual rig first (Rig & Render)", icon='INFO')
        col = layout.column(align=True)
        col.label(text="Grid (rig frame: x right, y down, z forward)")
        col.prop(s, "plan_x_m")
        col.prop(s, "plan_y_m")
        col.prop(s, "plan_z_m")
        col.prop(s, "plan_points")
        col = layout.column(align=True)
        col.prop(s, "plan_pixel_sigma")
        col.prop(s, "plan_length_mm")
        col.prop(s, "plan_quantity")
        col.prop(s, "plan_ranges")
        layout.operator("uw_stereo.plan_precision", icon='VIEW_PERSPECTIVE')
        if s.plan_summary:
            box = layout.box()
            for part in s.plan_summary.split("; "):
                box.label(text=part)
            box.label(text="Solid mode: Viewport Shading > Color > Attribute", icon='SHADING_SOLID')


classes = (UWSTEREO_PT_plan,)
