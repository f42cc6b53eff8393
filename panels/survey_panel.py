"""Sidebar panel "Survey": every pair of a survey folder on Dask (docs/surveys.md)."""

import bpy

from ..operators.names import SURVEY_TEXT
from .groups import RECONSTRUCT_AND_MEASURE
from .sidebar import SidebarPanel


class UWSTEREO_PT_survey(SidebarPanel, bpy.types.Panel):
    bl_label = "Survey"
    bl_idname = "UWSTEREO_PT_survey"
    bl_parent_id = RECONSTRUCT_AND_MEASURE
    bl_options = {'DEFAULT_CLOSED'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        col = layout.column(align=True)
        col.prop(s, "survey_folder")
        col.prop(s, "survey_out")
        col = layout.column(align=True)
        col.prop(s, "survey_scheduler")
        row = col.row()
        row.enabled = not s.survey_scheduler.strip()
        row.prop(s, "survey_workers")
        layout.operator("uw_stereo.survey", icon='PLAY')
        if not s.survey_folder:
            layout.label(text="Choose a survey folder (survey.json)", icon='INFO')
        if SURVEY_TEXT in bpy.data.texts:
            layout.label(text=f"Last summary: text '{SURVEY_TEXT}'", icon='TEXT')
        row = layout.row(align=True)
        row.prop(s, "survey_preview_points")
        row.operator("uw_stereo.load_survey", icon='IMPORT')
        if len(s.survey_pairs):
            layout.template_list("UI_UL_list", "uw_survey_pairs", s, "survey_pairs", s, "survey_active", rows=4)
            layout.operator("uw_stereo.survey_full_surface", icon='MESH_DATA')


classes = (UWSTEREO_PT_survey,)
