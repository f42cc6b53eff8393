"""Sidebar panel "Calibrate": the two stereo sets, the target, the housing facts."""

import bpy

from ..operators.names import CALIBRATION_TEXT
from .groups import IMAGES_AND_RIG
from .sidebar import SidebarPanel


class UWSTEREO_PT_calibrate(SidebarPanel, bpy.types.Panel):
    bl_label = "Calibrate"
    bl_idname = "UWSTEREO_PT_calibrate"
    bl_parent_id = IMAGES_AND_RIG

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        col = layout.column(align=True)
        col.prop(s, "air_set")
        col.prop(s, "water_set")
        col.prop(s, "target_spec")
        col = layout.column(align=True)
        col.prop(s, "port_type")
        if s.port_type == 'DOME':
            col.prop(s, "dome_radius_mm")
        col.prop(s, "air_housings")
        col.prop(s, "glass_thickness_mm")
        col.prop(s, "n_glass")
        col.prop(s, "n_water")
        col.prop(s, "estimate_water")
        col.prop(s, "calibration_dir")
        layout.operator("uw_stereo.calibrate", icon='PLAY')
        if not (s.air_set and s.water_set):
            layout.label(text="Choose an in-air and an underwater stereo set", icon='INFO')
        if CALIBRATION_TEXT in bpy.data.texts:
            layout.label(text=f"Report: text '{CALIBRATION_TEXT}'", icon='TEXT')
            layout.operator("uw_stereo.open_report", icon='URL')


classes = (UWSTEREO_PT_calibrate,)
