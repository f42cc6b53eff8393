"""Sidebar panel "Import": pair a stereo set and load it into the scene."""

import bpy

from .groups import IMAGES_AND_RIG
from .sidebar import SidebarPanel


class UWSTEREO_UL_pairs(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        from pathlib import Path

        row = layout.row()
        row.label(text=item.name, icon='IMAGE_DATA')
        row.label(text=f"{Path(item.left).name} | {Path(item.right).name}")


class UWSTEREO_PT_import(SidebarPanel, bpy.types.Panel):
    bl_label = "Import"
    bl_idname = "UWSTEREO_PT_import"
    bl_parent_id = IMAGES_AND_RIG

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        layout.prop(s, "import_mode")
        col = layout.column(align=True)
        if s.import_mode in ('FOLDERS', 'PATTERN'):
            col.prop(s, "import_folder")
            if s.import_mode == 'PATTERN':
                col.prop(s, "import_pattern")
        else:
            col.prop(s, "import_left")
            col.prop(s, "import_right")
            if s.import_mode == 'TIME':
                col.prop(s, "import_tolerance_s")
            if s.import_mode == 'VIDEO':
                col.prop(s, "video_find_offset")
                if not s.video_find_offset:
                    col.prop(s, "video_offset")
                col.prop(s, "video_step")
                col.prop(s, "video_out")
        layout.prop(s, "import_pack")
        layout.operator("uw_stereo.import_set", icon='IMPORT')
        if s.import_report:
            layout.label(text=s.import_report, icon='CHECKMARK')
        if s.pairs:
            layout.template_list("UWSTEREO_UL_pairs", "", s, "pairs", s, "active_pair", rows=3)
        layout.operator("uw_stereo.apply_defaults", icon='PREFERENCES')


classes = (UWSTEREO_UL_pairs, UWSTEREO_PT_import)
