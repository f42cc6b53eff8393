"""Sidebar panel "Rig & Render": the virtual housing rig, the target, poses and Cycles renders."""

import bpy

from ..operators.names import POSES_TEXT, RIG_ROOT, TARGET
from .groups import SIMULATE_AND_PLAN
from .sidebar import SidebarPanel


class UWSTEREO_PT_render(SidebarPanel, bpy.types.Panel):
    bl_label = "Rig & Render"
    bl_idname = "UWSTEREO_PT_render"
    bl_parent_id = SIMULATE_AND_PLAN

    def draw(self, context):
        layout = self.layout
        s = context.scene.uw_stereo
        has_rig = RIG_ROOT in bpy.data.objects
        layout.operator("uw_stereo.build_rig", icon='OUTLINER_OB_CAMERA')
        if not has_rig:
            layout.label(text="Build the virtual rig from the scene's rig", icon='INFO')
            return
        layout.operator("uw_stereo.rig_from_scene", icon='IMPORT')
        col = layout.column(align=True)
        col.prop(s, "water_medium")
        if s.water_medium:
            col.prop(s, "absorption_per_m")
            col.prop(s, "scattering_per_m")
            col.prop(s, "anisotropy")
            col.prop(s, "particles")
        col.operator("uw_stereo.set_water", icon='MOD_FLUIDSIM')
        col = layout.column(align=True)
        col.prop(s, "target_spec")
        col.prop(s, "emissive_target")
        col.operator("uw_stereo.add_target", icon='MESH_GRID')
        if TARGET not in bpy.data.objects:
            return
        col = layout.column(align=True)
        col.prop(s, "pose_count")
        col.prop(s, "depth_near")
        col.prop(s, "depth_far")
        col.prop(s, "max_tilt_deg")
        col.prop(s, "seed")
        col.operator("uw_stereo.generate_poses", icon='CON_OBJECTSOLVER')
        if POSES_TEXT not in bpy.data.texts:
            return
        col = layout.column(align=True)
        col.prop(s, "samples")
        col.prop(s, "device")
        col.prop(s, "output_dir")
        col.operator("uw_stereo.render_set", icon='RENDER_STILL')


classes = (UWSTEREO_PT_render,)
