"""The per-pixel oracle: Cycles against the exact model at every pixel, with no feature detection.

A plane ("UW Oracle Plane", placed in the rig's left frame) emits its own coordinates as colour:
(r, g, b) = (0.5 + x / 4h, 0.5 + y / 4h, 0.5) for a point (x, y) of the plane (its local frame, m;
h its half size), so x = 2h (r / b - 1): ratios, which no transmission factor changes. One sample
per pixel through a Gaussian pixel filter a hundredth of a pixel wide, into float EXR with no view
transform: each pixel tells where the ray through its centre lands, through the ports Cycles built.

:func:`residuals` then projects those points with :meth:`RefractiveCamera.project` and compares
with the pixels they were seen at: any error in the virtual rig's cameras (focal length, principal
point, pixel centres, y flip, pixel aspect) or its ports (distance, tilt, thickness, indices, dome
centre, normals) shows at every pixel. The lens distortion is the one thing checked elsewhere
(renders apply it as a remap after Cycles, :mod:`render`): the canvas is the undistorted pinhole's,
and a canvas pixel centre is compared at its distorted position.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

from ..uw_stereo_addon import RefractiveCamera, StereoRig, UWStereoError
from ..uw_stereo_addon.geometry.poses import Pose, rotation_from_axis_angle
from ..uw_stereo_addon.imaging.synthetic import distortion_canvas
from .blender_camera import apply_render_settings, blender_intrinsics
from .names import LEFT_FRAME, ORACLE_PLANE, camera, port
from .node_trees import node_tree
from .render import configure_cycles
from .rig_builder import PORT_TRIANGLE, build_rig
from .scene_builder import place_target

#: the Gaussian pixel filter's width (px), Cycles' smallest: every sample lands within a few
#: thousandths of a pixel of the centre (a box filter ignores its width: 0.0008 px RMS off)
FILTER_WIDTH_PX = 0.01
#: an error above this (px) is a crack: a ray through an edge shared by two triangles of a dome's cap
#: that Cycles' intersection misses (single pixels, 0.005-15 px off, 0.3-2e-4 of a dome image;
#: flat ports are single triangles and have none); counted apart from the RMS
CRACK_PX = 0.005


def _coordinate_material(half_size_m: float) -> bpy.types.Material:
    mat = bpy.data.materials.get(ORACLE_PLANE) or bpy.data.materials.new(ORACLE_PLANE)
    tree = node_tree(mat)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    emission = nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 1.0
    coords = nodes.new("ShaderNodeTexCoord")
    scale = nodes.new("ShaderNodeVectorMath")
    scale.operation = 'MULTIPLY_ADD'
    scale.inputs[1].default_value = (0.25 / half_size_m, 0.25 / half_size_m, 0.0)
    scale.inputs[2].default_value = (0.5, 0.5, 0.5)
    links.new(coords.outputs["Object"], scale.inputs[0])
    links.new(scale.outputs["Vector"], emission.inputs["Color"])
    links.new(emission.outputs[0], out.inputs["Surface"])
    return mat


def build_plane(half_size_m: float = 2.0) -> bpy.types.Object:
    """The oracle plane (a triangle around the square of half size ``half_size_m`` m in its local xy,
    z its normal) in the rig's collection, replacing an earlier one; place it with
    scene_builder.place_target."""
    frame = bpy.data.objects.get(LEFT_FRAME)
    if frame is None:
        raise UWStereoError(f"no '{LEFT_FRAME}' in this file: build the rig first")
    old = bpy.data.objects.get(ORACLE_PLANE)
    if old is not None:
        bpy.data.objects.remove(old)
    h = half_size_m
    mesh = bpy.data.meshes.get(ORACLE_PLANE) or bpy.data.meshes.new(ORACLE_PLANE)
    mesh.clear_geometry()
    mesh.from_pydata([(h * x, h * y, 0.0) for x, y, _ in PORT_TRIANGLE], [], [(0, 1, 2)])  # no inner edge
    mesh.materials.clear()
    mesh.materials.append(_coordinate_material(h))
    obj = bpy.data.objects.new(ORACLE_PLANE, mesh)
    frame.users_collection[0].objects.link(obj)
    obj["uw_half_size_m"] = h
    return obj


def render_plane(scene, side: str, pinhole, *, samples: int = 1) -> tuple[tuple, np.ndarray]:
    """Render camera ``side`` ('Left'/'Right') on the plane. Returns ``(canvas, xy)``: the canvas
    (width, height, x0, y0) as :func:`distortion_canvas` gives it (the image itself without
    distortion) and ``xy`` (height, width, 2), the plane point (m, plane frame) seen at each canvas
    pixel centre, NaN where the ray missed the plane. Only the plane and this camera's port are
    rendered; the objects' visibility, the scene camera and the output format are restored after
    (Cycles keeps the oracle's settings, which every render of the extension sets again)."""
    plane = bpy.data.objects.get(ORACLE_PLANE)
    if plane is None:
        raise UWStereoError(f"no '{ORACLE_PLANE}': build it first (build_plane)")
    canvas = distortion_canvas(pinhole)[0] if pinhole.has_distortion else (*pinhole.image_size, 0.0, 0.0)
    own = {plane.name, port(side, "Inner"), port(side, "Outer")}
    saved = [(o, o.hide_render) for o in scene.objects if o.type == 'MESH' and o.name not in own]
    render, cam_obj = scene.render, bpy.data.objects[camera(side)]
    saved_camera, saved_film = scene.camera, render.film_transparent
    saved_format = (render.image_settings.file_format, render.image_settings.color_mode,
                    render.image_settings.color_depth)
    cam = cam_obj.data
    saved_cam = (cam.lens, cam.shift_x, cam.shift_y)
    with tempfile.TemporaryDirectory(prefix="uw_oracle_") as tmp:
        path = Path(tmp) / "coordinates.exr"
        try:
            for o, _ in saved:
                o.hide_render = True
            configure_cycles(scene, samples=samples)
            scene.cycles.pixel_filter_type = 'GAUSSIAN'
            scene.cycles.filter_width = FILTER_WIDTH_PX
            render.film_transparent = True
            render.image_settings.file_format = 'OPEN_EXR'
            render.image_settings.color_mode = 'RGBA'
            render.image_settings.color_depth = '32'
            settings = blender_intrinsics(pinhole, canvas)
            cam.lens, cam.shift_x, cam.shift_y = settings["lens"], settings["shift_x"], settings["shift_y"]
            apply_render_settings(scene, settings)
            scene.camera = cam_obj
            render.filepath = str(path)
            render.use_file_extension = False
            bpy.ops.render.render(write_still=True)
            image = bpy.data.images.load(str(path))
            try:
                image.colorspace_settings.name = 'Non-Color'
                width, height = image.size
                rgba = np.empty(width * height * 4, np.float32)
                image.pixels.foreach_get(rgba)
            finally:
                bpy.data.images.remove(image)
        finally:
            for o, h in saved:
                o.hide_render = h
            scene.camera, render.film_transparent = saved_camera, saved_film
            (render.image_settings.file_format, render.image_settings.color_mode,
             render.image_settings.color_depth) = saved_format
            cam.lens, cam.shift_x, cam.shift_y = saved_cam
    rgba = rgba.reshape(height, width, 4)[::-1].astype(np.float64)  # Blender's rows run bottom-up
    h = float(plane["uw_half_size_m"])
    hit = (rgba[..., 3] > 0.999) & (rgba[..., 2] > 0.1)
    xy = np.full((height, width, 2), np.nan)
    xy[hit] = 2.0 * h * (rgba[hit][:, :2] / rgba[hit][:, 2:3] - 1.0)
    return canvas, xy


def residuals(cam: RefractiveCamera, canvas: tuple, xy: np.ndarray, cam_from_plane: np.ndarray) -> np.ndarray:
    """(height, width, 2) px over the canvas: the exact projection of the plane point each canvas
    pixel saw minus the image pixel of its centre; NaN where it saw no plane or lies off the image."""
    width, height, x0, y0 = canvas
    v, u = np.nonzero(np.isfinite(xy[..., 0]))
    canvas_px = np.column_stack([u + x0, v + y0]).astype(float)
    pinhole = cam.pinhole
    seen_at = pinhole.normalized_to_pixels(pinhole.distort(pinhole.pixels_to_normalized(canvas_px)))
    plane = np.column_stack([xy[v, u], np.zeros(len(u))])
    projection = cam.project(plane @ cam_from_plane[:3, :3].T + cam_from_plane[:3, 3])
    inside = projection.valid & pinhole.in_image(seen_at)
    errors = np.full((height, width, 2), np.nan)
    errors[v[inside], u[inside]] = (projection.pixels - seen_at)[inside]
    return errors


def summary(errors: np.ndarray) -> dict:
    """Figures of :func:`residuals`' errors: ``pixels`` (the count compared), ``rms`` (px, cracks left
    out), ``p999`` (px, the 99.9th percentile of all) and ``cracks``: pixels whose error is more
    than :data:`CRACK_PX` from the median of their 3x3 neighbourhood (a smooth error field, as a
    housing built wrong gives, has none)."""
    from scipy.ndimage import median_filter

    e = np.linalg.norm(errors, axis=-1)
    seen = np.isfinite(e)
    local = median_filter(np.where(seen, e, 0.0), size=3, mode="nearest")
    crack = seen & (np.abs(e - local) > CRACK_PX)
    sound = e[seen & ~crack]
    return {"pixels": int(seen.sum()), "rms": float(np.sqrt(np.mean(sound**2))),
            "p999": float(np.percentile(e[seen], 99.9)), "cracks": int(crack.sum())}


#: Housings built wrong, (example housing, parameter, by how much), that the oracle must see: 0.5 mm
#: in a port's distance or thickness, 0.02 in an index, a dome's centre 0.5 mm along its axis
MUTANTS = (("thick_far", "interface_distance_m", 5e-4), ("thin_close", "glass_thickness_m", 5e-4),
           ("thin_close", "n_glass", 0.02), ("tilted", "n_water", 0.02),
           ("dome", "glass_thickness_m", 5e-4), ("dome", "centre_m", (0.0, 0.0, 5e-4)),
           ("tank", "distance_m", 5e-4), ("tank", "glass_thickness_m", 5e-4))


def built_wrong(rig: StereoRig, attribute: str, delta) -> StereoRig:
    """``rig`` with ``attribute`` of each port (or of its shared interface) off by ``delta``."""
    def change(part):
        return dataclasses.replace(part, **{attribute: getattr(part, attribute) + np.asarray(delta)})

    return rig.with_housings(change)


def plane_pose(depth_m: float, tilt_x_deg: float, tilt_y_deg: float, offset_x_m: float = 0.0) -> np.ndarray:
    """left_from_plane (4x4): the plane ``depth_m`` ahead of the left camera (``offset_x_m`` to its
    right), turned ``tilt_x_deg`` about the camera's x axis, then ``tilt_y_deg`` about its y axis."""
    M = np.eye(4)
    M[:3, :3] = (rotation_from_axis_angle([np.radians(tilt_x_deg), 0.0, 0.0])
                 @ rotation_from_axis_angle([0.0, np.radians(tilt_y_deg), 0.0]))
    M[:3, 3] = [offset_x_m, 0.0, depth_m]
    return M


def check_rig(scene, built: StereoRig, truth: StereoRig, left_from_plane: np.ndarray, *,
              sides=("Left", "Right"), half_size_m: float = 2.0) -> dict:
    """Build the virtual rig of ``built`` in ``scene`` (replacing one there), render the plane at
    ``left_from_plane`` through each of ``sides`` and compare with the exact model of ``truth``
    (``built`` itself for the plain check; another rig shows what a housing built wrong costs).
    Returns {side: :func:`summary` with ``seconds``, the render time}."""
    build_rig(scene, built, replace=True)
    bpy.context.view_layer.update()  # the frames' world matrices, which place_target builds on
    place_target(build_plane(half_size_m), Pose(R=left_from_plane[:3, :3], t=left_from_plane[:3, 3]))
    right_from_left = np.eye(4)
    right_from_left[:3, :3], right_from_left[:3, 3] = truth.R, truth.T
    figures = {}
    for side in sides:
        cam, cam_from_left = (truth.left, np.eye(4)) if side == "Left" else (truth.right, right_from_left)
        start = time.perf_counter()
        canvas, xy = render_plane(scene, side, cam.pinhole)
        seconds = time.perf_counter() - start
        figures[side] = summary(residuals(cam, canvas, xy, cam_from_left @ left_from_plane)) | {"seconds": seconds}
    return figures
