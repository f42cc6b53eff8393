"""Scene settings of the extension: one PointerProperty, ``scene.uw_stereo``."""

import bpy


class UWSTEREO_PG_settings(bpy.types.PropertyGroup):
    """Per-scene settings of UW Stereo (stored in the .blend)."""

    rig_text: bpy.props.StringProperty(
        name="Rig Text",
        description="Text datablock holding the scene's stereo rig as JSON (survives save and reload)",
        default="UW Stereo Rig.json",
    )
    table_distances: bpy.props.StringProperty(
        name="Distances (m)",
        description="Object distances in metres, separated by spaces, for the refraction report",
        default="0.5 1 1.5 2 3 5",
    )
    reference_distance: bpy.props.FloatProperty(
        name="Reference (m)",
        description="Distance at which the refraction-absorbing pinhole of the report is fitted",
        default=1.5, min=0.05, soft_max=20.0, unit='LENGTH',
    )


classes = (UWSTEREO_PG_settings,)


def register_scene_settings():
    bpy.types.Scene.uw_stereo = bpy.props.PointerProperty(type=UWSTEREO_PG_settings)


def unregister_scene_settings():
    del bpy.types.Scene.uw_stereo
