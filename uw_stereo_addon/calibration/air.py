"""In-air calibration of a stereo rig with OpenCV: each camera by Zhang's method
(``cv2.calibrateCameraExtended`` on all of that camera's views), then R, T by
``cv2.stereoCalibrateExtended`` on the pairs with those intrinsics fixed (``CALIB_FIX_INTRINSIC``:
OpenCV's advice, the joint problem can diverge).

The target must be flat (chessboard, ChArUco, circle grid): OpenCV's initialisation needs a plane,
z = 0, so a target flat at another z is shifted onto it and the board poses shifted back.

Units: object points in metres (float32 for OpenCV, like the pixels), pixels OpenCV's ((0, 0) is
the centre of the top-left pixel), ``X_right = R @ X_left + T`` with T in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import CalibrationError
from ..geometry.camera import PinholeCamera
from ..geometry.poses import Pose, rotation_from_axis_angle
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig
from .observations import DetectionResult, MonoView

#: Fewest views: Zhang's method needs 3 views of the board at different orientations to separate
#: fx, fy, cx, cy from the board poses (2 only with the skew imposed, leaving nothing to spare).
MIN_VIEWS = 3

#: OpenCV's order of the intrinsics (cv2.calibrateCameraExtended's stdDeviationsIntrinsics).
PARAMETERS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")

#: The names ``fix`` takes and the OpenCV flag each sets (fixed coefficients are held at 0).
FIX_FLAGS = {"k1": "CALIB_FIX_K1", "k2": "CALIB_FIX_K2", "k3": "CALIB_FIX_K3", "k4": "CALIB_FIX_K4",
             "k5": "CALIB_FIX_K5", "k6": "CALIB_FIX_K6", "tangential": "CALIB_ZERO_TANGENT_DIST",
             "principal_point": "CALIB_FIX_PRINCIPAL_POINT", "aspect_ratio": "CALIB_FIX_ASPECT_RATIO"}

_DIST_FLAGS = {0: ("CALIB_FIX_K1", "CALIB_FIX_K2", "CALIB_FIX_K3", "CALIB_ZERO_TANGENT_DIST"),
               4: ("CALIB_FIX_K3",), 5: (), 8: ("CALIB_RATIONAL_MODEL",)}
_CRITERIA = (3, 100, np.finfo(float).eps)  # cv2.TERM_CRITERIA_COUNT | EPS


@dataclass(frozen=True, kw_only=True, eq=False)
class AirCalibration:
    """Both cameras' intrinsics and ``X_right = R @ X_left + T`` (T in metres), from views in air.

    :param rms_left_px, rms_right_px: RMS reprojection error of each camera's calibration, px.
    :param rms_stereo_px: RMS reprojection error of the stereo step (both images of every pair), px.
    :param std_left, std_right: standard deviation of every intrinsic, {name: sigma} (px for fx,
        fy, cx, cy; the coefficients' units), names from :data:`PARAMETERS`; 0 where held fixed.
    :param view_rms_left_px, view_rms_right_px: {view name: RMS px} of each camera's calibration.
    :param board_poses: {left view name: :class:`~uw_stereo_addon.geometry.poses.Pose`}
        left_from_target (X_left = R @ X_target + t, metres) from the left camera's calibration
        (turned 180 deg about the board centre where the detector numbered the corners last to
        first, see :mod:`.observations`).
    """

    left: PinholeCamera
    right: PinholeCamera
    R: np.ndarray
    T: np.ndarray
    rms_left_px: float
    rms_right_px: float
    rms_stereo_px: float
    std_left: dict
    std_right: dict
    view_rms_left_px: dict
    view_rms_right_px: dict
    board_poses: dict

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.T))

    def rig(self) -> StereoRig:
        """The calibrated rig, both cameras in air (``port=None``)."""
        return StereoRig(left=RefractiveCamera(pinhole=self.left), right=RefractiveCamera(pinhole=self.right),
                         R=self.R, T=self.T,
                         metadata={"calibration": "in air (OpenCV)",
                                   "rms_px": {"left": self.rms_left_px, "right": self.rms_right_px,
                                              "stereo": self.rms_stereo_px}})


def calibrate_air(detections: DetectionResult, *, dist_coeffs: int = 5, fix=()) -> AirCalibration:
    """Calibrate both cameras and the stereo pose from ``detections`` (see the module docstring).

    :param dist_coeffs: how many OpenCV distortion coefficients to estimate: 0, 4 (k1, k2, p1,
        p2), 5 (+ k3) or 8 (+ k4, k5, k6, the rational model).
    :param fix: names from :data:`FIX_FLAGS` of parameters to hold (at 0 for coefficients; the
        image centre for the principal point; fx = fy for the aspect ratio).
    """
    import cv2

    flags = opencv_flags(dist_coeffs, fix)
    z0 = plane_offset(detections.target)
    _check_views(detections)
    left, right = (calibrate_camera(views, detections.image_size, z0, dist_coeffs, flags, side)
                   for side, views in (("left", detections.left_views), ("right", detections.right_views)))
    views = detections.stereo_views
    n = max(dist_coeffs, 4)
    try:
        rms, _, _, _, _, R, T = cv2.stereoCalibrateExtended(
            [(v.object_points - (0.0, 0.0, z0)).astype(np.float32) for v in views],
            [v.left.astype(np.float32) for v in views], [v.right.astype(np.float32) for v in views],
            left.camera.K.copy(), left.camera.dist[:n].copy(), right.camera.K.copy(), right.camera.dist[:n].copy(),
            detections.image_size, None, None, flags=cv2.CALIB_FIX_INTRINSIC, criteria=_CRITERIA)[:7]
    except cv2.error as e:
        raise CalibrationError(f"OpenCV could not solve the stereo pose ({e.err}); check that the pairs show "
                               f"the same board in both images") from None
    return AirCalibration(left=left.camera, right=right.camera, R=R, T=T.ravel(), rms_left_px=left.rms_px,
                          rms_right_px=right.rms_px, rms_stereo_px=float(rms), std_left=left.std,
                          std_right=right.std, view_rms_left_px=left.view_rms_px, view_rms_right_px=right.view_rms_px,
                          board_poses=left.poses)


def opencv_flags(dist_coeffs: int = 5, fix=()) -> int:
    """OpenCV's calibration flags for ``dist_coeffs`` coefficients (0, 4, 5 or 8) and the parameters
    ``fix`` names (see :func:`calibrate_air`)."""
    import cv2

    if dist_coeffs not in _DIST_FLAGS:
        raise CalibrationError(f"dist_coeffs: expected 0, 4, 5 or 8, got {dist_coeffs!r}")
    if isinstance(fix, str) or set(fix) - set(FIX_FLAGS):
        raise CalibrationError(f"fix: expected a list of names out of {', '.join(FIX_FLAGS)}, got {fix!r}")
    flags = 0
    for name in (*_DIST_FLAGS[dist_coeffs], *(FIX_FLAGS[f] for f in fix)):
        flags |= getattr(cv2, name)
    return flags


def plane_offset(target) -> float:
    """z (m) of the plane of a flat target's points, in the target frame."""
    z = np.asarray(target.points, dtype=float)[:, 2]
    if np.ptp(z) > 1e-9:
        raise CalibrationError(f"target {target.spec}: its points are not in one plane z = const; the in-air "
                               f"calibration needs a flat target (chessboard, ChArUco or circle grid)")
    return float(z.mean())


def _check_views(detections: DetectionResult) -> None:
    for label, views, why in (
            ("left", detections.left_views, "for Zhang's method"),
            ("right", detections.right_views, "for Zhang's method"),
            ("stereo", detections.stereo_views, "for a stable stereo pose (1 is the bare minimum)")):
        if len(views) < MIN_VIEWS:
            raise CalibrationError(
                f"{label}: {len(views)} usable view(s); at least {MIN_VIEWS} are needed {why}, with the board "
                f"at different orientations (tilted by 20 deg or more in different directions; 10-20 views over "
                f"the whole image are better). Add images where the board is found whole")
        for v in views:
            arrays = [v.object_points] + ([v.pixels] if isinstance(v, MonoView) else [v.left, v.right])
            if not all(np.all(np.isfinite(a)) for a in arrays):
                raise CalibrationError(f"{label} view {v.name}: NaN or infinite coordinates in the detections")


class CameraCalibration(NamedTuple):
    """One camera by Zhang's method: the camera, RMS (px), sigmas of its intrinsics, per-view RMS and
    the board poses (camera_from_target)."""

    camera: PinholeCamera
    rms_px: float
    std: dict       # {parameter: sigma}
    view_rms_px: dict
    poses: dict     # {view: Pose} camera_from_target


def calibrate_camera(views, image_size, z0: float, dist_coeffs: int, flags: int, side: str) -> CameraCalibration:
    """Zhang's calibration (``cv2.calibrateCameraExtended``) of one camera's mono ``views`` of a flat
    target at z = ``z0`` (m, target frame) with ``dist_coeffs`` coefficients and OpenCV ``flags``;
    ``side`` names the camera in errors."""
    import cv2

    objects = [(v.object_points - (0.0, 0.0, z0)).astype(np.float32) for v in views]
    try:
        rms, K, dist, rvecs, tvecs, std, _, per_view = cv2.calibrateCameraExtended(
            objects, [v.pixels.astype(np.float32) for v in views], image_size, np.eye(3),
            np.zeros(8 if dist_coeffs == 8 else 5), flags=flags, criteria=_CRITERIA)
    except cv2.error as e:
        raise CalibrationError(f"{side}: OpenCV could not calibrate the camera ({e.err}); the views are degenerate "
                               f"(boards all parallel, or points on a line): add views with the board tilted") from None
    poses = {}
    for v, rvec, tvec in zip(views, rvecs, tvecs):
        R = rotation_from_axis_angle(rvec)
        poses[v.name] = Pose(R, tvec.ravel() - R[:, 2] * z0)  # back from the plane z = 0 to the target frame
    return CameraCalibration(camera=PinholeCamera(K=K, image_size=image_size, dist=dist.ravel()[:dist_coeffs]),
                             rms_px=float(rms), std=dict(zip(PARAMETERS[:4 + dist_coeffs], std.ravel().tolist())),
                             view_rms_px={v.name: float(e) for v, e in zip(views, per_view.ravel())}, poses=poses)
