"""The extension's preferences: the defaults a NEW file's UW Stereo settings start from (a user's
usual housings, water, working range, click noise and quality filters, render settings). Saved
files keep their own settings; "Apply Defaults" copies the defaults into the current scene."""

import bpy
from bpy.app.handlers import persistent

from .errors import reports_errors
from .properties import UWSTEREO_PG_settings

#: scene settings that have a default in the preferences (same names, same definitions)
DEFAULT_FIELDS = ("glass_thickness_mm", "n_glass", "n_water", "correct_near", "correct_far", "pixel_sigma",
                  "max_gap_mm", "max_sigma_pct", "samples", "device")
PACKAGE = __package__.rpartition(".")[0]  # the extension's module, e.g. bl_ext.user_default.uw_stereo


class UWSTEREO_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE
    __annotations__ = {name: UWSTEREO_PG_settings.__annotations__[name] for name in DEFAULT_FIELDS}

    def draw(self, context):
        layout = self.layout
        layout.label(text="Defaults of a new file's UW Stereo settings (saved files keep theirs)")
        for name in DEFAULT_FIELDS:
            layout.prop(self, name)


def preferences():
    addon = bpy.context.preferences.addons.get(PACKAGE)
    return addon.preferences if addon is not None else None


def apply_defaults(scene) -> None:
    prefs = preferences()
    if prefs is None:
        return
    for name in DEFAULT_FIELDS:
        setattr(scene.uw_stereo, name, getattr(prefs, name))
    scene.uw_stereo.defaults_applied = True


@persistent
def _defaults_for_new_files(_filepath):
    if bpy.data.filepath:  # a saved file: its settings are the user's, never replaced
        return
    for scene in bpy.data.scenes:
        if not scene.uw_stereo.defaults_applied:
            apply_defaults(scene)


class UWSTEREO_OT_apply_defaults(bpy.types.Operator):
    """Set this scene's UW Stereo settings to the defaults in the extension's preferences"""

    bl_idname = "uw_stereo.apply_defaults"
    bl_label = "Apply Defaults"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        if preferences() is None:
            self.report({'ERROR'}, "The extension's preferences are not available")
            return {'CANCELLED'}
        apply_defaults(context.scene)
        self.report({'INFO'}, "Applied the preferences' defaults to this scene")
        return {'FINISHED'}


classes = (UWSTEREO_AP_preferences, UWSTEREO_OT_apply_defaults)


def register():
    bpy.app.handlers.load_post.append(_defaults_for_new_files)


def unregister():
    if _defaults_for_new_files in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_defaults_for_new_files)
