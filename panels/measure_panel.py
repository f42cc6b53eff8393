"""Sidebar panel "Measure": lengths and heights from clicks, the measurement list, quality filters."""

import bpy

from .sidebar import SidebarPanel


class UWSTEREO_UL_measurements(bpy.types.UIList):
    """The measurement list: label, value, species; the items failing the quality rules in red.
    Filter by label (the list's search field), kind and failing rules; sort by a field."""

    filter_kind: bpy.props.EnumProperty(
        name="Kind", default='ALL',
        items=[('ALL', "All Kinds", ""), ('LENGTH', "Lengths", ""), ('HEIGHT', "Heights", ""),
               ('PLANE', "Planes", ""), ('COUNT', "Counts", "")])
    failing_only: bpy.props.BoolProperty(name="Failing Only", default=False,
                                         description="Show only the measurements failing a quality rule")
    sort_by: bpy.props.EnumProperty(
        name="Sort By", default='ORDER',
        items=[('ORDER', "List Order", ""), ('LABEL', "Label", ""), ('VALUE', "Value", ""), ('SIGMA', "Sigma", ""),
               ('RANGE', "Range", ""), ('SPECIES', "Species", "")])

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        from ..operators.measure_ops import measurement_problems
        from ..operators.measurement_records import failures

        failed = failures(context.scene, item)
        row = layout.row()
        row.alert = bool(failed)
        stale = measurement_problems(context.scene, item)
        icons = {'LENGTH': 'DRIVER_DISTANCE', 'HEIGHT': 'EMPTY_SINGLE_ARROW', 'PLANE': 'MESH_PLANE', 'COUNT': 'DOT'}
        row.label(text=item.label, icon='ERROR' if (stale or failed) else icons[item.kind])
        if item.kind == 'COUNT':
            row.label(text=f"{item.number} at {item.range_m:.2f} m")
        else:
            sigma = f" ± {item.sigma_mm:.2f}" if item.sigma_mm > 0 else ""
            row.label(text=f"{item.value_mm:.2f}{sigma} mm" + (" RMS" if item.kind == 'PLANE' else ""))
        row.label(text=item.species or "-")

    def draw_filter(self, context, layout):
        row = layout.row(align=True)
        row.prop(self, "filter_name", text="")
        row.prop(self, "filter_kind", text="")
        row.prop(self, "failing_only", toggle=True, icon='ERROR')
        row = layout.row(align=True)
        row.prop(self, "sort_by")
        row.prop(self, "use_filter_sort_reverse", text="", icon='SORT_DESC')

    def filter_items(self, context, data, propname):
        from ..operators.measurement_records import list_order

        items = getattr(data, propname)
        shown, order = list_order(context.scene, items, name=self.filter_name, kind=self.filter_kind,
                                  failing_only=self.failing_only, sort_by=self.sort_by)
        flags = [self.bitflag_filter_item if keep else 0 for keep in shown]
        new_position = [0] * len(order)  # Blender wants each item's new position (and reverses itself)
        for position, index in enumerate(order):
            new_position[index] = position
        return flags, new_position if self.sort_by != 'ORDER' else []


class UWSTEREO_PT_measure(SidebarPanel, bpy.types.Panel):
    bl_label = "Measure"
    bl_idname = "UWSTEREO_PT_measure"
    bl_parent_id = "UWSTEREO_PT_reconstruct_and_measure"

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        if s.rig_text not in bpy.data.texts:
            layout.label(text="Calibrate or load a rig first", icon='INFO')
        col = layout.column(align=True)
        col.prop(s, "pixel_sigma")
        col.prop(s, "max_curve_px")
        box = layout.box()
        box.label(text="Quality Rules (0: off)")
        col = box.column(align=True)
        for rule in ("max_sigma_pct", "max_range_m", "max_gap_mm", "max_obliquity_deg", "max_reprojection_px"):
            col.prop(s, rule)
        col = layout.column(align=True)
        col.prop(s, "click_left_image")
        col.prop(s, "click_right_image")
        col.prop(s, "click_refine")
        layout.label(text="In an Image Editor: sidebar > UW Stereo > Click Points", icon='RESTRICT_SELECT_OFF')
        row = layout.row(align=True)
        row.operator("uw_stereo.measure_length", icon='DRIVER_DISTANCE')
        row.operator("uw_stereo.measure_height", icon='EMPTY_SINGLE_ARROW')
        row.operator("uw_stereo.measure_count", icon='DOT')
        layout.label(text="On the model (selected vertices):")
        row = layout.row(align=True)
        row.operator("uw_stereo.model_length")
        row.operator("uw_stereo.model_plane")
        row.operator("uw_stereo.model_heights")
        row = layout.row(align=True)
        row.operator("uw_stereo.import_detections", icon='IMPORT')
        row.operator("uw_stereo.import_measurements", icon='IMPORT')
        if not s.measurements:
            layout.label(text="No measurements yet", icon='INFO')
            return
        layout.template_list("UWSTEREO_UL_measurements", "", s, "measurements", s, "active_measurement", rows=4)
        row = layout.row(align=True)
        row.operator("uw_stereo.remove_measurement", icon='REMOVE')
        row.operator("uw_stereo.export_measurements", icon='EXPORT')
        if 0 <= s.active_measurement < len(s.measurements):
            _draw_active(layout, context, s.measurements[s.active_measurement])


def _draw_active(layout, context, item):
    """The active measurement: its numbers, the rules it fails, why it is stale, its user fields."""
    from ..operators.measure_ops import measurement_problems
    from ..operators.measurement_records import failures, record_of

    box = layout.box()
    box.label(text=f"{item.label} ({item.source}): {item.value_mm:.2f} mm at {item.range_m:.2f} m")
    if item.sigma_mm > 0:
        cal = "n/a" if item.sigma_calibration_mm < 0 else f"{item.sigma_calibration_mm:.2f}"
        box.label(text=f"sigma {item.sigma_mm:.2f} mm: clicks {item.sigma_pixels_mm:.2f}, calibration {cal}")
        box.label(text=f"ray gap {item.gap_mm:.2f} mm, reprojection {item.reprojection_px:.2f} px")
    if item.points_json:
        r = record_of(item)
        box.label(text=f"direction {r.direction_deg:.0f} deg off the axis, obliquity {r.obliquity_deg:.0f} deg"
                  if item.kind != 'COUNT' else f"direction {r.direction_deg:.0f} deg off the axis")
    for rule in failures(context.scene, item):
        box.label(text=f"fails: {rule}", icon='ERROR')
    for problem in measurement_problems(context.scene, item):
        box.label(text=problem, icon='ERROR')
    col = box.column(align=True)
    col.prop(item, "species")
    col.prop(item, "number")
    col.prop(item, "comment")
    row = col.row(align=True)
    row.prop(item, "frame")
    row.prop(item, "time_s")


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
