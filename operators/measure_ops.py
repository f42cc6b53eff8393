"""Measurement operators: lengths and heights from points clicked in both images of a pair (each
operator also runs headless with its inputs as properties), the measurement list kept in the
.blend, CSV export, and a 3-D polyline per measurement in the collection "UW Measurements" (placed
in the left camera's frame "UW Left Frame" when the rig is built). The measurements on a model
(selected vertices) are in model_ops."""

from pathlib import Path

import bpy
import numpy as np

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.imaging.imagesets import load_grey, single_pair
from ..uw_stereo_addon.measurement.clicks import check_clicks
from ..uw_stereo_addon.measurement.dataset import Record, write_dataset, write_fish_table
from ..uw_stereo_addon.measurement.measures import measure_height, measure_polyline
from ..uw_stereo_addon.measurement.photometric import refine_height
from ..uw_stereo_addon.project.clicks import match_along_curves
from ..uw_stereo_addon.project.config import CURVE_RANGE_M, DEFAULT_PIXEL_SIGMA_PX
from .errors import reports_errors
from .measurement_records import failures, record_of, rig_digest, rules_of, store_record
from .rig_store import load_stored_rig


def parse_points(text: str) -> np.ndarray:
    """'xl yl xr yr; xl yl xr yr; ...' -> (N, 4) pixels."""
    try:
        rows = [[float(v) for v in part.replace(",", " ").split()] for part in text.split(";") if part.strip()]
    except ValueError:
        raise UWStereoError(f"points: '{text}' is not 'xl yl xr yr; ...' (numbers, px)") from None
    if not rows or any(len(r) != 4 for r in rows):
        raise UWStereoError("points: give each point as four numbers 'xl yl xr yr', points separated by ';'")
    return np.array(rows)


def measurement_problems(scene, item) -> list[str]:
    """What makes a stored measurement stale: a replaced calibration, images that are gone."""
    problems = []
    if item.rig_digest != rig_digest(scene):
        problems.append("made with another calibration (the scene's rig was replaced)")
    for side in ("left_image", "right_image"):
        path = getattr(item, side)
        if path and not Path(bpy.path.abspath(path)).is_file():
            problems.append(f"{side.replace('_', ' ')} {Path(path).name} is missing")
    on_model = not item.left_image and item.source not in ("", "clicks")
    if on_model and item.source not in bpy.data.objects:
        problems.append(f"object {item.source} was deleted (the values are kept)")
    return problems


class _ClickInputs:
    """The inputs every click measurement takes (operator properties, so it also runs headless)."""

    left_image: bpy.props.StringProperty(name="Left Image", subtype='FILE_PATH')
    right_image: bpy.props.StringProperty(name="Right Image", subtype='FILE_PATH')
    points: bpy.props.StringProperty(name="Points", description="'xl yl xr yr; ...' ORIGINAL pixels of each point")
    label: bpy.props.StringProperty(name="Label", default="")
    point_sigmas: bpy.props.StringProperty(name="Point Sigmas",
                                           description="Pixel noise of each point (px, space separated); empty: "
                                                       "the scene's Click Sigma for every point")
    refine: bpy.props.BoolProperty(name="Refine Right Clicks", default=False,
                                   description="Move each right click to the best template match along the epipolar "
                                               "curve of its left click (needs the images)")

    @classmethod
    def poll(cls, context):
        return context.scene.uw_stereo.rig_text in bpy.data.texts

    def _inputs(self, context):
        """(rig, left px, right px, warnings); raises UWStereoError with the reason."""
        rig = load_stored_rig(context.scene)
        if self.left_image or self.right_image:
            pair = single_pair(bpy.path.abspath(self.left_image), bpy.path.abspath(self.right_image))
            if tuple(pair.image_size) != tuple(rig.left.image_size):
                raise UWStereoError(f"the images are {pair.image_size[0]}x{pair.image_size[1]} px, the calibration "
                                    f"is for {rig.left.image_size[0]}x{rig.left.image_size[1]} px")
        q = parse_points(self.points)
        s = context.scene.uw_stereo
        warnings = []
        if self.refine or self._fits_images():
            if not (self.left_image and self.right_image):
                raise UWStereoError("refining the clicks needs the left and right images")
            left, right = load_grey(bpy.path.abspath(self.left_image)), load_grey(bpy.path.abspath(self.right_image))
        if self.refine:
            q[:, 2:], weak = match_along_curves(rig, left, right, q[:, :2], q[:, 2:], range(len(q)))
            warnings += [f"point {k + 1}: the best match along the curve correlates only {score:.2f}; check the "
                         f"right click" for k, score in weak]
        if self._fits_images():
            ql, qr, fitted = refine_height(rig, left, right, q[:, :2], q[:, 2:])
            q, warnings = np.hstack([ql, qr]), warnings + fitted
        return rig, q, warnings + check_clicks(rig, q[:, :2], q[:, 2:], max_curve_px=s.max_curve_px,
                                               depth_range_m=CURVE_RANGE_M)

    def _fits_images(self) -> bool:
        return False

    def _sigmas(self, context, n: int):
        if not self.point_sigmas.strip() and self._fits_images():  # the fitted top, then the base points
            return np.array([DEFAULT_PIXEL_SIGMA_PX["top"]] + [DEFAULT_PIXEL_SIGMA_PX["plane"]] * (n - 1))
        if not self.point_sigmas.strip():
            return context.scene.uw_stereo.pixel_sigma
        try:
            sigmas = np.array([float(v) for v in self.point_sigmas.replace(",", " ").split()])
        except ValueError:
            raise UWStereoError(f"point sigmas: '{self.point_sigmas}' is not a list of numbers (px)") from None
        if len(sigmas) != n or not np.all(sigmas > 0):
            raise UWStereoError(f"point sigmas: give one positive value (px) per point, {n} in all")
        return sigmas

    def _measured(self, context, measure):
        """(clicks (N, 4), measure(rig, left px, right px, pixel_sigma=...), warnings), the warnings
        reported; raises UWStereoError with the reason."""
        rig, q, warnings = self._inputs(context)
        result = measure(rig, q[:, :2], q[:, 2:], pixel_sigma=self._sigmas(context, len(q)))
        for w in warnings:
            self.report({'WARNING'}, w)
        return q, result, warnings

    def _store(self, context, kind, value_m, sigma_m, sigma_pixels_m, sigma_cal_m, q, points, gap_m, reproj_px,
               warnings):
        """The measurement as a list item (and its polyline)."""
        s = context.scene.uw_stereo
        left, right = self.left_image, self.right_image
        record = Record(label=self.label or f"{kind.title()} {len(s.measurements) + 1}", kind=kind,
                        value_mm=value_m * 1e3, points_m=points, pixels=q, sigma_mm=sigma_m * 1e3,
                        sigma_pixels_mm=sigma_pixels_m * 1e3,
                        sigma_calibration_mm=np.nan if sigma_cal_m is None else sigma_cal_m * 1e3,
                        range_m=float(np.mean(np.linalg.norm(points, axis=1))), gap_mm=gap_m * 1e3,
                        reprojection_px=reproj_px, left_image=left, right_image=right, pair=Path(left).name,
                        source=f"{Path(left).name} / {Path(right).name}" if left else "clicks",
                        warnings="; ".join(warnings))
        return self._keep(context, record)

    def _keep(self, context, record):
        """``record`` into the list (and its polyline); the quality rules it fails reported."""
        item = store_record(context.scene, record)
        failed = failures(context.scene, item)
        if failed:
            self.report({'WARNING'}, f"{item.label} fails the quality rules: " + "; ".join(failed))
        return item


class UWSTEREO_OT_measure_length(_ClickInputs, bpy.types.Operator):
    """Length (mm +- sigma) of the polyline through points clicked in both images"""

    bl_idname = "uw_stereo.measure_length"
    bl_label = "Measure Length"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        q, m, warnings = self._measured(context, measure_polyline)
        item = self._store(context, "length", m.length_m, m.sigma_m, m.sigma_pixels_m, m.sigma_calibration_m, q,
                           m.points, m.max_gap_m, m.max_reprojection_px, warnings)
        self.report({'INFO'}, f"{item.label}: {item.value_mm:.2f} +- {item.sigma_mm:.2f} mm at {item.range_m:.2f} m")
        return {'FINISHED'}


class UWSTEREO_OT_measure_height(_ClickInputs, bpy.types.Operator):
    """Height (mm +- sigma) of the first clicked point above the plane through the others (3 or more)"""

    bl_idname = "uw_stereo.measure_height"
    bl_label = "Measure Height"
    bl_options = {'REGISTER', 'UNDO'}

    fit_images: bpy.props.BoolProperty(
        name="Fit Top and Base to the Images", default=False,
        description="Fit the base plane to the images around the base points, and the top as a cone or dome "
                    "standing on it (far finer than clicks; needs the images)")

    def _fits_images(self) -> bool:
        return self.fit_images

    @reports_errors
    def execute(self, context):
        q, h, warnings = self._measured(context, measure_height)
        item = self._store(context, "height", h.height_m, h.sigma_m, h.sigma_pixels_m, h.sigma_calibration_m, q,
                           np.array([h.top, h.foot]), h.max_gap_m, h.max_reprojection_px, warnings)
        self.report({'INFO'}, f"{item.label}: {item.value_mm:.2f} +- {item.sigma_mm:.2f} mm above a base plane "
                              f"(residual RMS {h.plane.rms_m * 1e3:.2f} mm)")
        return {'FINISHED'}


class UWSTEREO_OT_measure_count(_ClickInputs, bpy.types.Operator):
    """Count individuals (fish, colonies) at a point clicked in both images: kept with its 3-D position, range and direction, as the fish-measurement tools' 3-D points"""

    bl_idname = "uw_stereo.measure_count"
    bl_label = "Count"
    bl_options = {'REGISTER', 'UNDO'}

    number: bpy.props.IntProperty(name="Number", default=1, min=1, description="Individuals counted at the point")
    species: bpy.props.StringProperty(name="Species", description="Species or class of what is counted")

    @reports_errors
    def execute(self, context):
        from ..uw_stereo_addon.reconstruction.triangulation import triangulate

        rig, q, warnings = self._inputs(context)
        if len(q) != 1:
            raise UWStereoError(f"a count is one point clicked in both images, got {len(q)}")
        for w in warnings:
            self.report({'WARNING'}, w)
        tri = triangulate(rig, q[:, :2], q[:, 2:])
        if not tri.valid.all():
            raise UWStereoError("the two clicks do not meet in front of both cameras: not the same point?")
        s = context.scene.uw_stereo
        left = self.left_image
        record = Record(label=self.label or f"Count {len(s.measurements) + 1}", kind="count", value_mm=np.nan,
                        points_m=tri.points, pixels=q, gap_mm=float(tri.gap[0]) * 1e3,
                        reprojection_px=float(np.max(tri.reprojection_px)), left_image=left,
                        right_image=self.right_image, pair=Path(left).name, number=self.number, species=self.species,
                        source=f"{Path(left).name} / {Path(self.right_image).name}" if left else "clicks",
                        warnings="; ".join(warnings))
        item = self._keep(context, record)
        self.report({'INFO'}, f"{item.label}: {item.number} at {item.range_m:.2f} m")
        return {'FINISHED'}


class UWSTEREO_OT_remove_measurement(bpy.types.Operator):
    """Remove the active measurement from the list (and its 3-D polyline)"""

    bl_idname = "uw_stereo.remove_measurement"
    bl_label = "Remove Measurement"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        s = context.scene.uw_stereo
        return 0 <= s.active_measurement < len(s.measurements)

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        uid = s.measurements[s.active_measurement].uid
        for obj in [o for o in bpy.data.objects if o.get("uw_stereo_measurement") == uid]:
            bpy.data.objects.remove(obj)
        s.measurements.remove(s.active_measurement)
        s.active_measurement = max(0, min(s.active_measurement, len(s.measurements) - 1))
        return {'FINISHED'}


class UWSTEREO_OT_export_measurements(bpy.types.Operator):
    """Export the measurement list as CSV (the field dataset, or the fish-measurement tools' layout); changes no scene data: the file is written on disk only and undo does not remove it"""

    bl_idname = "uw_stereo.export_measurements"
    bl_label = "Export Measurements (CSV)"

    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH')
    filter_glob: bpy.props.StringProperty(default="*.csv", options={'HIDDEN'})
    table: bpy.props.EnumProperty(
        name="Table", default='DATASET',
        items=[('DATASET', "Field Dataset", ("Every field and the quality verdict (docs/measurements.md); reads back "
                                             "with Import Measurements")),
               ('FISH', "Fish-Measurement Tools", ("Lengths and counts in the column layout of the common stereo-video "
                                                   "fish-measurement tools (docs/measurements.md gives the mapping)"))])
    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False)

    @classmethod
    def poll(cls, context):
        return len(context.scene.uw_stereo.measurements) > 0

    @reports_errors
    def invoke(self, context, event):
        self.filepath = self.filepath or "measurements.csv"
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def execute(self, context):
        records = [record_of(item) for item in context.scene.uw_stereo.measurements]
        path = bpy.path.abspath(self.filepath)
        if self.table == 'FISH':
            _, left_out = write_fish_table(path, records, overwrite=self.overwrite)
            note = f" ({left_out} heights or planes left out: the layout holds lengths and counts)" if left_out else ""
            self.report({'INFO'}, f"Wrote {len(records) - left_out} measurement(s) to {self.filepath}{note}")
        else:
            write_dataset(path, records, rules_of(context.scene), overwrite=self.overwrite)
            self.report({'INFO'}, f"Wrote {len(records)} measurement(s) to {self.filepath}")
        return {'FINISHED'}


classes = (UWSTEREO_OT_measure_length, UWSTEREO_OT_measure_height, UWSTEREO_OT_measure_count,
           UWSTEREO_OT_remove_measurement,
           UWSTEREO_OT_export_measurements)
