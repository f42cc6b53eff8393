"""Operators on the scene's stereo rig: load from a file, export, and the refraction report."""

import bpy

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.geometry.refraction_table import format_table, refraction_table
from ..uw_stereo_addon.geometry.rig import StereoRig, describe_camera
from .errors import reports_errors
from .names import REFRACTION_TEXT
from .rig_store import load_stored_rig, store_rig, stored_rig_text
from .texts import write_text


def _parse_distances(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise UWStereoError(f"distances: '{text}' is not a list of numbers in metres") from None
    if not values or min(values) <= 0:
        raise UWStereoError(f"distances: give one or more positive distances in metres, got '{text}'")
    return values


class UWSTEREO_OT_load_rig(bpy.types.Operator):
    """Load a stereo rig (calibration JSON) into this scene"""

    bl_idname = "uw_stereo.load_rig"
    bl_label = "Load Rig"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH')
    filter_glob: bpy.props.StringProperty(default="*.json", options={'HIDDEN'})
    replace_existing: bpy.props.BoolProperty(
        name="Replace Existing", description="Replace the rig already stored in this scene", default=False)

    @reports_errors
    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def execute(self, context):
        scene = context.scene
        if stored_rig_text(scene) is not None and not self.replace_existing:
            self.report({'ERROR'}, f"This scene already holds a rig (text '{scene.uw_stereo.rig_text}'); "
                                   f"enable 'Replace Existing' to replace it")
            return {'CANCELLED'}
        rig = StereoRig.load_json(bpy.path.abspath(self.filepath))
        store_rig(scene, rig)
        self.report({'INFO'}, f"Loaded rig, baseline {rig.baseline_m * 1e3:.1f} mm")
        return {'FINISHED'}


class UWSTEREO_OT_export_rig(bpy.types.Operator):
    """Export the scene's stereo rig as uw-stereo JSON or OpenCV YAML; changes no scene data: the file is written on disk only and undo does not remove it"""

    bl_idname = "uw_stereo.export_rig"
    bl_label = "Export Rig"

    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH')
    file_format: bpy.props.EnumProperty(
        name="Format",
        items=[('JSON', "uw-stereo JSON", "The whole rig, housings included"),
               ('YAML', "OpenCV YAML", "The pinhole parts (K1, D1, K2, D2, R, T) for cv2.FileStorage")],
        default='JSON')
    overwrite: bpy.props.BoolProperty(name="Overwrite", description="Replace an existing file", default=False)

    @classmethod
    def poll(cls, context):
        return stored_rig_text(context.scene) is not None

    @reports_errors
    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def execute(self, context):
        rig = load_stored_rig(context.scene)
        path = bpy.path.abspath(self.filepath)
        if self.file_format == 'JSON':
            out = rig.save_json(path, overwrite=self.overwrite)
        else:
            out = rig.export_opencv_yaml(path, overwrite=self.overwrite)
        self.report({'INFO'}, f"Wrote {out}")
        return {'FINISHED'}


class UWSTEREO_OT_refraction_report(bpy.types.Operator):
    """Tabulate how far each housing's refraction moves image points, over distance"""

    bl_idname = "uw_stereo.refraction_report"
    bl_label = "Refraction Report"
    bl_options = {'REGISTER', 'UNDO'}  # noqa: RUF012 (Blender's own class attribute, read at registration)

    report_text: bpy.props.StringProperty(name="Text", default=REFRACTION_TEXT)

    @classmethod
    def poll(cls, context):
        return stored_rig_text(context.scene) is not None

    @reports_errors
    def execute(self, context):
        settings = context.scene.uw_stereo
        rig = load_stored_rig(context.scene)
        distances = _parse_distances(settings.table_distances)
        ref = settings.reference_distance
        parts = []
        for name, cam in (("left", rig.left), ("right", rig.right)):
            parts.append(describe_camera(name, cam))
            if cam.port is not None:
                parts.append(format_table(refraction_table(cam, distances, reference_m=ref), reference_m=ref))
        text = write_text(self.report_text, "\n\n".join(parts) + "\n")
        self.report({'INFO'}, f"Refraction report written to text '{text.name}'")
        return {'FINISHED'}


classes = (UWSTEREO_OT_load_rig, UWSTEREO_OT_export_rig, UWSTEREO_OT_refraction_report)
