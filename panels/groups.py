"""The three top-level panels of the "UW Stereo" tab; every other sidebar panel is a sub-panel of one
of them (its ``bl_parent_id``), in the order of the work: images and rig, reconstruct and measure,
simulate and plan. The parents draw nothing of their own."""

import bpy

from .sidebar import SidebarPanel

#: bl_idname of each parent panel (the sub-panels name these in ``bl_parent_id``)
IMAGES_AND_RIG = "UWSTEREO_PT_images_and_rig"
RECONSTRUCT_AND_MEASURE = "UWSTEREO_PT_reconstruct_and_measure"
SIMULATE_AND_PLAN = "UWSTEREO_PT_simulate_and_plan"


class UWSTEREO_PT_images_and_rig(SidebarPanel, bpy.types.Panel):
    """Import the images, load or calibrate the rig"""

    bl_label = "Images and Rig"
    bl_idname = IMAGES_AND_RIG
    bl_order = 0

    def draw(self, context):
        pass


class UWSTEREO_PT_reconstruct_and_measure(SidebarPanel, bpy.types.Panel):
    """Correct and rectify, reconstruct surfaces, measure"""

    bl_label = "Reconstruct and Measure"
    bl_idname = RECONSTRUCT_AND_MEASURE
    bl_order = 1

    def draw(self, context):
        pass


class UWSTEREO_PT_simulate_and_plan(SidebarPanel, bpy.types.Panel):
    """The virtual rig and its Cycles renders, the precision planner"""

    bl_label = "Simulate and Plan"
    bl_idname = SIMULATE_AND_PLAN
    bl_order = 2
    bl_options = {'DEFAULT_CLOSED'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    def draw(self, context):
        pass


classes = (UWSTEREO_PT_images_and_rig, UWSTEREO_PT_reconstruct_and_measure, UWSTEREO_PT_simulate_and_plan)
