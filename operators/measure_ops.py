"""Measurement operators: lengths and heights from points clicked in both images of a pair (each
operator also runs headless with its inputs as properties), the measurement list kept in the
.blend, CSV export, and a 3-D polyline per measurement in the collection "UW Measurements" (placed
in the left camera's frame "UW Left Frame" when the rig is built). The measurements on a model
(selected vertices) are in model_ops."""

import hashlib
import json
import uuid
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.imaging.imagesets import load_grey, single_pair
from ..uw_stereo_addon.io.tables import write_table
from ..uw_stereo_addon.measurement.clicks import check_clicks
from ..uw_stereo_addon.measurement.measures import measure_height, measure_polyline, quality_problems
from ..uw_stereo_addon.measurement.photometric import refine_height
from ..uw_stereo_addon.project.clicks import match_along_curves
from ..uw_stereo_addon.project.config import CURVE_RANGE_M, DEFAULT_PIXEL_SIGMA_PX
from .errors import reports_errors
from .names import LEFT_FRAME, MEASUREMENTS
from .rig_store import load_stored_rig, stored_rig_text

CSV_COLUMNS = ("label", "kind", "source", "left_image", "right_image", "value_mm", "sigma_mm", "sigma_pixels_mm",
               "sigma_calibration_mm", "range_m", "gap_mm", "reprojection_px", "pixels", "points_m")


def rig_digest(scene) -> str:
    text = stored_rig_text(scene)
    return hashlib.sha1(text.as_string().encode()).hexdigest() if text else ""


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


def _show(item, points: np.ndarray) -> None:
    """The measurement as a polyline object in the collection MEASUREMENTS, in the left camera's frame."""
    coll = bpy.data.collections.get(MEASUREMENTS)
    if coll is None:
        coll = bpy.data.collections.new(MEASUREMENTS)
        bpy.context.scene.collection.children.link(coll)
    mesh = bpy.data.meshes.new(item.label)
    mesh.from_pydata([tuple(map(float, p)) for p in points], [(i, i + 1) for i in range(len(points) - 1)], [])
    obj = bpy.data.objects.new(item.label, mesh)
    coll.objects.link(obj)
    frame = bpy.data.objects.get(LEFT_FRAME)
    if frame is not None:
        obj.parent = frame
        obj.matrix_parent_inverse = Matrix.Identity(4)
    obj["uw_stereo_measurement"] = item.uid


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
        """(clicks (N, 4), measure(rig, left px, right px, pixel_sigma=...)), the warnings reported;
        raises UWStereoError with the reason."""
        rig, q, warnings = self._inputs(context)
        result = measure(rig, q[:, :2], q[:, 2:], pixel_sigma=self._sigmas(context, len(q)))
        for w in warnings:
            self.report({'WARNING'}, w)
        return q, result

    def _store(self, context, kind, value_m, sigma_m, sigma_pixels_m, sigma_cal_m, q, points, gap_m, reproj_px):
        s = context.scene.uw_stereo
        item = s.measurements.add()
        item.label = self.label or f"{kind.title()} {len(s.measurements)}"
        item.uid = uuid.uuid4().hex
        item.kind, item.left_image, item.right_image = kind, self.left_image, self.right_image
        item.source = f"{Path(self.left_image).name} / {Path(self.right_image).name}" if self.left_image else "clicks"
        item.pixels_json, item.points_json = json.dumps(q.tolist()), json.dumps(np.asarray(points).tolist())
        item.value_mm, item.sigma_mm, item.sigma_pixels_mm = value_m * 1e3, sigma_m * 1e3, sigma_pixels_m * 1e3
        item.sigma_calibration_mm = -1.0 if sigma_cal_m is None else sigma_cal_m * 1e3
        item.range_m = float(np.mean(np.linalg.norm(points, axis=1)))
        item.gap_mm, item.reprojection_px, item.rig_digest = gap_m * 1e3, reproj_px, rig_digest(context.scene)
        s.active_measurement = len(s.measurements) - 1
        _show(item, np.asarray(points))
        return item


class UWSTEREO_OT_measure_length(_ClickInputs, bpy.types.Operator):
    """Length (mm +- sigma) of the polyline through points clicked in both images"""

    bl_idname = "uw_stereo.measure_length"
    bl_label = "Measure Length"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        q, m = self._measured(context, measure_polyline)
        problems = quality_problems(m, max_gap_m=s.max_gap_mm * 1e-3, max_sigma_pct=s.max_sigma_pct)
        if problems:
            self.report({'ERROR'}, "Rejected by the quality filter: " + "; ".join(problems) + " (nothing stored)")
            return {'CANCELLED'}
        item = self._store(context, 'LENGTH', m.length_m, m.sigma_m, m.sigma_pixels_m, m.sigma_calibration_m, q,
                           m.points, m.max_gap_m, m.max_reprojection_px)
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
        q, h = self._measured(context, measure_height)
        item = self._store(context, 'HEIGHT', h.height_m, h.sigma_m, h.sigma_pixels_m, h.sigma_calibration_m, q,
                           np.array([h.top, h.foot]), h.max_gap_m, h.max_reprojection_px)
        self.report({'INFO'}, f"{item.label}: {item.value_mm:.2f} +- {item.sigma_mm:.2f} mm above a base plane "
                              f"(residual RMS {h.plane.rms_m * 1e3:.2f} mm)")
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

    def execute(self, context):
        s = context.scene.uw_stereo
        uid = s.measurements[s.active_measurement].uid
        for obj in [o for o in bpy.data.objects if o.get("uw_stereo_measurement") == uid]:
            bpy.data.objects.remove(obj)
        s.measurements.remove(s.active_measurement)
        s.active_measurement = max(0, min(s.active_measurement, len(s.measurements) - 1))
        return {'FINISHED'}


class UWSTEREO_OT_export_measurements(bpy.types.Operator):
    """Export the measurement list as CSV; changes no scene data: the file is written on disk only and undo does not remove it"""

    bl_idname = "uw_stereo.export_measurements"
    bl_label = "Export Measurements (CSV)"

    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH')
    filter_glob: bpy.props.StringProperty(default="*.csv", options={'HIDDEN'})
    overwrite: bpy.props.BoolProperty(name="Overwrite", default=False)

    @classmethod
    def poll(cls, context):
        return len(context.scene.uw_stereo.measurements) > 0

    def invoke(self, context, event):
        self.filepath = self.filepath or "measurements.csv"
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def execute(self, context):
        items = list(context.scene.uw_stereo.measurements)
        columns = {c: [] for c in CSV_COLUMNS}
        for item in items:
            for c in CSV_COLUMNS:
                if c == "pixels":
                    columns[c].append(item.pixels_json)
                elif c == "points_m":
                    columns[c].append(item.points_json)
                elif c in ("sigma_mm", "sigma_pixels_mm", "sigma_calibration_mm") and getattr(item, c) <= 0:
                    columns[c].append("")  # not known (a model measurement, or a rig without covariance)
                else:
                    columns[c].append(getattr(item, c))
        write_table(bpy.path.abspath(self.filepath), {c: np.array(v, dtype=object) for c, v in columns.items()},
                    overwrite=self.overwrite)
        self.report({'INFO'}, f"Wrote {len(items)} measurement(s) to {self.filepath}")
        return {'FINISHED'}


classes = (UWSTEREO_OT_measure_length, UWSTEREO_OT_measure_height, UWSTEREO_OT_remove_measurement,
           UWSTEREO_OT_export_measurements)
