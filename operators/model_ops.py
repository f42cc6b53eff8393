"""Measurements on a model: lengths, a base plane and heights from the selected vertices of a mesh
(recovered points, a dense surface or a multi-pair model; metres, in the left camera's frame where
the rig is in the file, else world coordinates), kept in the same measurement list as the click
measurements (measure_ops)."""

import json
import uuid

import bpy
import numpy as np

from ..uw_stereo_addon import UWStereoError
from ..uw_stereo_addon.measurement.measures import fit_plane, heights_above_plane, polyline_length
from .errors import reports_errors
from .measurement_records import rig_digest
from .names import LEFT_FRAME


def selected_points(context) -> tuple[object, np.ndarray]:
    """The active mesh object and its selected vertices (N, 3) in metres, in the left camera's frame
    ("UW Left Frame", the rig frame of the click measurements; world coordinates where there is no
    rig), in the order they were selected where Blender knows it (edit mode), else by index."""
    import bmesh

    obj = context.active_object
    if obj is None or obj.type != 'MESH':
        raise UWStereoError("select a mesh (recovered points or a stereo mesh) and its vertices to measure on")
    if obj.mode == 'EDIT':
        bm = bmesh.from_edit_mesh(obj.data)
        ordered = [v for v in bm.select_history if isinstance(v, bmesh.types.BMVert)]
        rest = [v for v in bm.verts if v.select and v not in ordered]
        cos = [v.co for v in ordered + rest]
    else:
        cos = [v.co for v in obj.data.vertices if v.select]
    # world coordinates (the object's scale and parents applied), metres as Blender's units are, then
    # the left camera's frame (the rig frame, as the click measurements) where the rig is in the file
    context.view_layer.update()  # matrix_world is refreshed by a depsgraph update only
    world = np.array([tuple(obj.matrix_world @ co) for co in cos]).reshape(-1, 3)
    frame = bpy.data.objects.get(LEFT_FRAME)
    if frame is None:
        return obj, world
    rig_from_world = np.linalg.inv(np.array([list(row) for row in frame.matrix_world], dtype=float))
    return obj, world @ rig_from_world[:3, :3].T + rig_from_world[:3, 3]


def _store_model(context, kind, label, obj, value_m, points) -> object:
    s = context.scene.uw_stereo
    item = s.measurements.add()
    item.label, item.kind, item.uid, item.source = label, kind, uuid.uuid4().hex, obj.name
    item.value_mm, item.sigma_mm, item.sigma_pixels_mm, item.sigma_calibration_mm = value_m * 1e3, 0.0, 0.0, -1.0
    item.points_json = json.dumps(np.asarray(points).tolist())
    item.range_m = float(np.mean(np.linalg.norm(points, axis=1)))
    item.rig_digest = rig_digest(context.scene)
    s.active_measurement = len(s.measurements) - 1
    return item


class UWSTEREO_OT_model_length(bpy.types.Operator):
    """Length of the polyline through the selected vertices of the active mesh (selection order)"""

    bl_idname = "uw_stereo.model_length"
    bl_label = "Length on Model"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        obj, pts = selected_points(context)
        if len(pts) < 2:
            raise UWStereoError(f"select 2 or more vertices, got {len(pts)}")
        item = _store_model(context, 'LENGTH', f"Model length {len(context.scene.uw_stereo.measurements) + 1}",
                            obj, polyline_length(pts), pts)
        self.report({'INFO'}, f"{item.label}: {item.value_mm:.2f} mm through {len(pts)} vertices of {obj.name}")
        return {'FINISHED'}


class UWSTEREO_OT_model_plane(bpy.types.Operator):
    """Fit a plane to the selected vertices (residual statistics); it becomes the base plane for heights"""

    bl_idname = "uw_stereo.model_plane"
    bl_label = "Fit Base Plane"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        obj, pts = selected_points(context)
        plane = fit_plane(pts)
        s = context.scene.uw_stereo
        s.base_plane, s.base_plane_object = (*plane.normal, plane.d), obj.name
        item = _store_model(context, 'PLANE', f"Plane {len(s.measurements) + 1}", obj, plane.rms_m, pts)
        self.report({'INFO'}, f"{item.label}: {plane.count} points, residual RMS {plane.rms_m * 1e3:.3f} mm, mean "
                              f"{plane.mean_abs_m * 1e3:.3f} mm, max {plane.max_abs_m * 1e3:.3f} mm")
        return {'FINISHED'}


class UWSTEREO_OT_model_heights(bpy.types.Operator):
    """Heights of the selected vertices above the base plane (fitted before on the same object)"""

    bl_idname = "uw_stereo.model_heights"
    bl_label = "Heights Above Plane"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        s = context.scene.uw_stereo
        obj, pts = selected_points(context)
        if not s.base_plane_object or not any(s.base_plane[:3]):
            raise UWStereoError("fit a base plane first (select base vertices, Fit Base Plane)")
        if s.base_plane_object != obj.name:
            raise UWStereoError(f"the base plane was fitted on '{s.base_plane_object}', not on '{obj.name}'")
        if len(pts) == 0:
            raise UWStereoError("select the vertices whose heights to measure")
        h = heights_above_plane(s.base_plane[:3], s.base_plane[3], pts)
        item = _store_model(context, 'HEIGHT', f"Model height {len(s.measurements) + 1}", obj, h.max_abs_m,
                            np.array([pts[h.top], h.foot]))
        self.report({'INFO'}, f"{item.label}: highest {item.value_mm:.2f} mm, mean {h.mean_abs_m * 1e3:.2f} mm "
                              f"over {len(pts)} vertices")
        return {'FINISHED'}


classes = (UWSTEREO_OT_model_length, UWSTEREO_OT_model_plane, UWSTEREO_OT_model_heights)
