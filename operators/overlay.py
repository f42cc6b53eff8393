"""Viewport overlay: each measurement's value and sigma written beside its 3-D polyline (blf text
at the projected midpoint, in every 3D View; nothing is drawn headless)."""

import blf
import bpy
from bpy_extras.view3d_utils import location_3d_to_region_2d
from mathutils import Vector

_handle = None


def _draw():
    context = bpy.context
    scene = context.scene
    if scene is None or not hasattr(scene, "uw_stereo") or context.region_data is None:
        return
    objects = {o.get("uw_stereo_measurement"): o for o in scene.objects if o.get("uw_stereo_measurement")}
    font = 0
    blf.size(font, 14)
    for item in scene.uw_stereo.measurements:
        obj = objects.get(item.uid)
        if obj is None or obj.type != 'MESH' or not obj.data.vertices:
            continue
        mid = sum((obj.matrix_world @ v.co for v in obj.data.vertices), Vector()) / len(obj.data.vertices)
        xy = location_3d_to_region_2d(context.region, context.region_data, mid)
        if xy is None:
            continue
        blf.color(font, 1.0, 0.9, 0.2, 1.0)
        blf.position(font, xy.x + 6, xy.y + 6, 0)
        sigma = f" ± {item.sigma_mm:.1f}" if item.sigma_mm > 0 else ""
        blf.draw(font, f"{item.label}: {item.value_mm:.1f}{sigma} mm")


def register():
    global _handle
    if _handle is None:
        _handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), 'WINDOW', 'POST_PIXEL')


def unregister():
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, 'WINDOW')
        _handle = None
