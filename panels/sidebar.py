"""Where every UW Stereo panel lives: the "UW Stereo" tab of the 3D View sidebar."""


class SidebarPanel:
    """Mixin for the UW Stereo panels (put it before bpy.types.Panel in the bases)."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "UW Stereo"
