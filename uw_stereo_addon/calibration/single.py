"""One camera at a time: in-air intrinsics (Zhang) then its housing underwater, as many dome-port
users calibrate (issue 15). The same exact refractive bundle adjustment as the stereo rig's
(:func:`~.refractive.calibrate_refractive` with ``right=None``), on mono views.

- :func:`detect_views`: the target's points in each image of a list, as mono views;
- :func:`calibrate_single`: Zhang in air, then the housing underwater (two-step: intrinsics fixed),
  or both jointly (``joint``: intrinsics and housing from the in-air and underwater views together);
  ``air_housings`` says whether the in-air images were taken with the housing on;
- :func:`held_out_rms`: how well a calibrated camera predicts views it was not fitted to, with only
  each board's pose free (the cross-check of a model on images it has not seen).

Units: metres, OpenCV camera frame and pixels ((0, 0) is the centre of the top-left pixel).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CalibrationError
from ..geometry.poses import rotation_from_axis_angle
from ..geometry.refractive import RefractiveCamera, paraxial_magnification
from ..imaging.imagesets import load_grey
from .air import calibrate_camera, opencv_flags, plane_offset
from .observations import MIN_VIEW_POINTS, MonoView, detect_image
from .refractive import HousingFacts, RefractiveCalibration, initial_poses, calibrate_refractive


@dataclass(frozen=True)
class SingleCalibration:
    """In-air intrinsics (``air_camera``, no housing: Zhang's pinhole), their RMS (px), and the
    refractive calibration of the camera in its housing (``refractive.rig.left``)."""

    air_camera: RefractiveCamera
    air_rms_px: float
    refractive: RefractiveCalibration

    @property
    def camera(self) -> RefractiveCamera:
        """The calibrated camera in its housing, underwater."""
        return self.refractive.rig.left


def detect_views(paths, target) -> tuple[list[MonoView], tuple[int, int]]:
    """(mono views of every image where at least :data:`MIN_VIEW_POINTS` target points are found,
    named by file name; the common image size (w, h) px). Raises CalibrationError when the images
    differ in size."""
    views, size = [], None
    for path in paths:
        image = load_grey(path)
        shape = (image.shape[1], image.shape[0])
        if size is not None and shape != size:
            raise CalibrationError(f"{path}: {shape[0]}x{shape[1]} px, the other images are {size[0]}x{size[1]} px; "
                                   f"one camera's images must all have the same size")
        size = shape
        found = detect_image(image, target)
        if len(found.ids) >= MIN_VIEW_POINTS:
            views.append(MonoView(name=Path(path).name, ids=found.ids, object_points=target.points[found.ids],
                                  pixels=found.pixels))
    if size is None:
        raise CalibrationError("no images given")
    return views, size


def calibrate_single(air_views, water_views, image_size, target, facts: HousingFacts, *, air_housings: bool,
                     joint: bool = False, dist_coeffs: int = 5) -> SingleCalibration:
    """Zhang's calibration of the in-air views, then the housing from the underwater views.

    :param facts: the housing (a dome where ``facts.dome_inner_radius_m`` is given, else a flat port).
    :param air_housings: the in-air images were taken with the housing on. In the two-step method
        the in-air pinhole then absorbs the housing in air (nearly nothing for a dome, a small
        change of focal length for a flat port); with ``joint`` the in-air views are modelled
        exactly through the housing with air outside.
    :param joint: estimate intrinsics and housing from both sets together (else intrinsics fixed).
    """
    if len(air_views) < 3:
        raise CalibrationError(f"{len(air_views)} in-air view(s) with the target found; Zhang's method needs at "
                               f"least 3, with the board tilted in different directions")
    air = calibrate_camera(air_views, image_size, plane_offset(target), dist_coeffs, opencv_flags(dist_coeffs),
                           "camera")
    refractive = calibrate_refractive(air.camera, None, np.eye(3), np.zeros(3), water_views, (facts,),
                                      air_views=air_views if joint else (), air_housings=air_housings)
    return SingleCalibration(air_camera=RefractiveCamera(pinhole=air.camera), air_rms_px=air.rms_px,
                             refractive=refractive)


def held_out_rms(camera: RefractiveCamera, views) -> tuple[float, dict]:
    """(RMS px over all points, {view name: RMS px}) of ``camera`` on ``views`` (mono), each view's
    board pose fitted alone (6 parameters, least squares from a paraxial solvePnP start) and nothing
    else: how well the model predicts images it was not calibrated on."""
    from scipy.optimize import least_squares

    ratio = 1.0 if camera.port is None else paraxial_magnification(camera.port)
    per_view, squares, count = {}, 0.0, 0
    for view, q0 in zip(views, initial_poses(camera.pinhole, views, ratio)):
        def residuals(q, view=view):
            X = view.object_points @ rotation_from_axis_angle(q[:3]).T + q[3:]
            d = camera.project(X).pixels - view.pixels
            return np.where(np.isfinite(d), d, 1000.0).ravel()

        r = least_squares(residuals, q0, method="lm", x_scale="jac").fun
        per_view[view.name] = float(np.sqrt(np.mean(r ** 2) * 2))
        squares, count = squares + float(r @ r), count + len(view.ids)
    return float(np.sqrt(squares / max(count, 1))), per_view
