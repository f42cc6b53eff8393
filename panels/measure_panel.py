"""Sidebar panel "Measure": lengths and heights from clicks, the measurement list, quality filters."""

import bpy

from .sidebar import SidebarPanel


class UWSTEREO_UL_measurements(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        from ..operators.measure_ops import measurement_problems

        problems = measurement_problems(context.scene, item)
        row = layout.row()
        row.label(text=item.label, icon='ERROR' if problems else ('DRIVER_DISTANCE' if item.kind == 'LENGTH' else 'EMPTY_SINGLE_ARROW'))
        sigma = f" ± {item.sigma_mm:.2f}" if item.sigma_mm > 0 else ""
        row.label(text=f"{item.value_mm:.2f}{sigma} mm" + (" RMS" if item.kind == 'PLANE' else ""))


class UWSTEREO_PT_measure(SidebarPanel, bpy.types.Panel):
    bl_label = "Measure"
    bl_idname = "UWSTEREO_PT_measure"
    bl_parent_id = "UWSTEREO_PT_reconstruct_and_measure"

    def draw(self, context):
        from ..operators.measure_ops import measurement_problems

        layout = self.layout
        s = context.scene.uw_stereo
        if s.rig_text not in bpy.data.texts:
            layout.label(text="Calibrate or load a rig first", icon='INFO')
        col = layout.column(align=True)
        col.prop(s, "pixel_sigma")
        col.prop(s, "max_gap_mm")
        col.prop(s, "max_sigma_pct")
        col.prop(s, "max_curve_px")
        col = layout.column(align=True)
        col.prop(s, "click_left_image")
        col.prop(s, "click_right_image")
        col.prop(s, "click_refine")
        layout.label(text="In an Image Editor: sidebar > UW Stereo > Click Points", icon='RESTRICT_SELECT_OFF')
        row = layout.row(align=True)
        row.operator("uw_stereo.measure_length", icon='DRIVER_DISTANCE')
        row.operator("uw_stereo.measure_height", icon='EMPTY_SINGLE_ARROW')
        layout.label(text="On the model (selected vertices):")
        row = layout.row(align=True)
        row.operator("uw_stereo.model_length")
        row.operator("uw_stereo.model_plane")
        row.operator("uw_stereo.model_heights")
        if not s.measurements:
            layout.label(text="No measurements yet", icon='INFO')
            return
        layout.template_list("UWSTEREO_UL_measurements", "", s, "measurements", s, "active_measurement", rows=4)
        row = layout.row(align=True)
        row.operator("uw_stereo.remove_measurement", icon='REMOVE')
        row.operator("uw_stereo.export_measurements", icon='EXPORT')
        if 0 <= s.active_measurement < len(s.measurements):
            item = s.measurements[s.active_measurement]
            box = layout.box()
            box.label(text=f"{item.label} ({item.source}): {item.value_mm:.2f} mm at {item.range_m:.2f} m")
            if item.sigma_mm > 0:
                cal = "n/a" if item.sigma_calibration_mm < 0 else f"{item.sigma_calibration_mm:.2f}"
                box.label(text=f"sigma {item.sigma_mm:.2f} mm: clicks {item.sigma_pixels_mm:.2f}, calibration {cal}")
                box.label(text=f"ray gap {item.gap_mm:.2f} mm, reprojection {item.reprojection_px:.2f} px")
            for problem in measurement_problems(context.scene, item):
                box.label(text=problem, icon='ERROR')


class UWSTEREO_PT_click(bpy.types.Panel):
    """The Image Editor's UW Stereo tab: where clicking starts."""

    bl_label = "UW Stereo"
    bl_idname = "UWSTEREO_PT_click"
    bl_space_type = 'IMAGE_EDITOR'
    bl_region_type = 'UI'
    bl_category = "UW Stereo"

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        col = layout.column(align=True)
        col.prop(s, "click_left_image")
        col.prop(s, "click_right_image")
        col.prop(s, "click_refine")
        layout.operator("uw_stereo.click_points", icon='RESTRICT_SELECT_OFF')
        if s.rig_text not in bpy.data.texts:
            layout.label(text="Calibrate or load a rig first", icon='INFO')


classes = (UWSTEREO_UL_measurements, UWSTEREO_PT_measure, UWSTEREO_PT_click)
