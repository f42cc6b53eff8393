"""The measurement list as a field dataset: import a dataset CSV written by Export Measurements
(or the CLI's measure), and a detector's boxes or keypoints (COCO JSON or CSV) as measurement
seeds that are refined on the exact epipolar curves and measured as clicks are."""

from pathlib import Path

import bpy

from ..uw_stereo_addon.measurement.dataset import read_dataset
from ..uw_stereo_addon.measurement.detections import read_detections
from ..uw_stereo_addon.project.config import DEFAULT_PIXEL_SIGMA_PX
from ..uw_stereo_addon.project.results import measure_clicks, records
from ..uw_stereo_addon.project.seeds import clicked_from_detections
from .errors import reports_errors
from .measurement_records import failures, store_record
from .rig_store import load_stored_rig


class UWSTEREO_OT_import_measurements(bpy.types.Operator):
    """Add the measurements of a field-dataset CSV (Export Measurements, or the CLI's measure) to the list, as they were measured"""

    bl_idname = "uw_stereo.import_measurements"
    bl_label = "Import Measurements (CSV)"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH')
    filter_glob: bpy.props.StringProperty(default="*.csv", options={'HIDDEN'})

    @reports_errors
    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def execute(self, context):
        found = read_dataset(bpy.path.abspath(self.filepath))
        for r in found:
            store_record(context.scene, r, rig_digest_value="")  # made elsewhere: its rig is not the scene's
        self.report({'INFO'}, f"Imported {len(found)} measurement(s) from {Path(self.filepath).name}")
        return {'FINISHED'}


class UWSTEREO_OT_import_detections(bpy.types.Operator):
    """Measure a detector's objects: each left-image detection (keypoints, or a box's long middle line) seeds a length whose right points are found on the exact epipolar curves, refined and measured as clicks are"""

    bl_idname = "uw_stereo.import_detections"
    bl_label = "Measure Detections"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: bpy.props.StringProperty(name="Detections", subtype='FILE_PATH',
                                       description="COCO JSON or CSV of boxes or keypoints per image")
    filter_glob: bpy.props.StringProperty(default="*.json;*.csv", options={'HIDDEN'})
    stereo_set: bpy.props.StringProperty(name="Stereo Set", subtype='DIR_PATH',
                                         description="The folder (left/ and right/) the detections' images are in")
    refine: bpy.props.EnumProperty(
        name="Refine", default='match',
        items=[('match', "Match", "Keep each left point; match its right point along the exact epipolar curve"),
               ('corner', "Checker Corner", "Move both points onto the nearest checker corner (scale-bar targets)"),
               ('none', "None", "Keep the curve matches as they are")])
    detector_sigma: bpy.props.FloatProperty(name="Detector Sigma (px)", default=1.0, min=0.01, max=20.0,
                                            description="Pixel noise of a detected point not moved onto a corner")
    pixel_origin: bpy.props.EnumProperty(
        name="Pixel Origin", default='centre',
        items=[('centre', "Pixel Centre", "(0, 0) is the centre of the top-left pixel (OpenCV)"),
               ('corner', "Image Corner", "(0, 0) is the top-left corner of the image")])

    @classmethod
    def poll(cls, context):
        return context.scene.uw_stereo.rig_text in bpy.data.texts

    @reports_errors
    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def execute(self, context):
        rig = load_stored_rig(context.scene)
        folder = Path(bpy.path.abspath(self.stereo_set or context.scene.uw_stereo.import_folder))
        scenes = {folder.name or "set": folder}
        clicked = clicked_from_detections(rig, read_detections(bpy.path.abspath(self.filepath),
                                                               pixel_origin=self.pixel_origin),
                                          scenes, refine=self.refine)
        sigmas = dict(DEFAULT_PIXEL_SIGMA_PX, none=self.detector_sigma, match=self.detector_sigma)
        results = measure_clicks(rig, clicked, scenes, pixel_sigma=sigmas)
        failing = 0
        for r in records(results):
            item = store_record(context.scene, r)
            failing += bool(failures(context.scene, item))
        self.report({'INFO'} if not failing else {'WARNING'},
                    f"Measured {len(results)} detection(s)" + (f"; {failing} fail the quality rules" if failing else ""))
        return {'FINISHED'}


classes = (UWSTEREO_OT_import_measurements, UWSTEREO_OT_import_detections)
