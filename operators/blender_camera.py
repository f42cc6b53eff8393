"""Bridge: a PinholeCamera <-> a Blender camera with the scene's render settings, exactly (the
lens distortion aside, which renders apply after rendering).

Per-camera render settings (image size, pixel aspect) cannot live on a Blender camera (they are
the scene's): rig_builder keeps them as custom properties of the camera object (``uw_image_size``,
``uw_pixel_aspect``, with the lens distortion ``uw_distortion`` that Blender cannot render), and the
renderer applies them per camera (:func:`apply_render_settings`).
"""

from __future__ import annotations

import numpy as np

from ..uw_stereo_addon import PinholeCamera, StereoRig
from .errors import RigBuildError
from .names import SIDES

SENSOR_WIDTH_MM = 36.0
CV_FROM_BLENDER_CAM = np.diag([1.0, -1.0, -1.0])  # same matrix both ways
MIN_PORT_DISTANCE_M = 0.0005


def check_representable(rig: StereoRig) -> None:
    """Raise :class:`RigBuildError` for what a Blender camera cannot render."""
    for side, cam in zip(SIDES, (rig.left, rig.right)):
        if cam.pinhole.skew != 0:
            raise RigBuildError(
                f"{side.lower()} camera: K has skew {cam.pinhole.skew:g} px; Blender cameras cannot "
                f"render skew. Set it to zero and recalibrate")
        if cam.port is not None and cam.port.clearance_m < MIN_PORT_DISTANCE_M:
            raise RigBuildError(
                f"{side.lower()} camera: the port glass is {cam.port.clearance_m * 1e3:g} mm from the centre "
                f"of projection; Blender cannot render glass closer than {MIN_PORT_DISTANCE_M * 1e3:g} mm "
                f"(camera rays start there)")


def blender_intrinsics(pinhole: PinholeCamera, canvas=None) -> dict:
    """Blender camera and render settings that reproduce ``pinhole`` exactly (without its
    distortion) on a canvas ``(width, height, x0, y0)`` px: an image of that size whose top-left
    pixel centre is the pixel (x0, y0) of the camera's image (default: the image itself).

    Blender (sensor fit HORIZONTAL, sensor width w_s): fx = lens * W / w_s; pixel aspect
    a_y / a_x = fx / fy; the optical axis hits the OpenCV pixel ((W - 1) / 2 - shift_x W,
    (H - 1) / 2 + shift_y W fy / fx).
    """
    W, H, x0, y0 = canvas if canvas is not None else (*pinhole.image_size, 0.0, 0.0)
    fx, fy, cx, cy = pinhole.fx, pinhole.fy, pinhole.cx - x0, pinhole.cy - y0
    ycor = fx / fy
    aspect_x, aspect_y = (1.0, ycor) if ycor >= 1 else (1.0 / ycor, 1.0)
    return {
        "lens": fx * SENSOR_WIDTH_MM / W,
        "sensor_width": SENSOR_WIDTH_MM,
        "shift_x": ((W - 1) / 2 - cx) / W,
        "shift_y": (cy - (H - 1) / 2) * ycor / W,
        "resolution": (int(W), int(H)),
        "pixel_aspect": (aspect_x, aspect_y),
    }


def pinhole_from_blender(cam_data, resolution, pixel_aspect, dist) -> PinholeCamera:
    """Inverse of :func:`blender_intrinsics` for a camera with sensor fit HORIZONTAL."""
    if cam_data.sensor_fit != 'HORIZONTAL' or cam_data.type != 'PERSP':
        raise RigBuildError(f"camera '{cam_data.name}': expected a perspective camera with sensor fit "
                            f"Horizontal (as the rig builder makes it)")
    W, H = resolution
    fx = cam_data.lens * W / cam_data.sensor_width
    ycor = pixel_aspect[1] / pixel_aspect[0]
    fy = fx / ycor
    cx = (W - 1) / 2 - cam_data.shift_x * W
    cy = (H - 1) / 2 + cam_data.shift_y * W / ycor
    return PinholeCamera(K=[[fx, 0, cx], [0, fy, cy], [0, 0, 1]], image_size=(W, H), dist=dist)


def apply_render_settings(scene, settings: dict) -> None:
    """Scene resolution and pixel aspect for one camera (see :func:`blender_intrinsics`)."""
    r = scene.render
    r.resolution_x, r.resolution_y = settings["resolution"]
    r.resolution_percentage = 100
    r.pixel_aspect_x, r.pixel_aspect_y = settings["pixel_aspect"]
