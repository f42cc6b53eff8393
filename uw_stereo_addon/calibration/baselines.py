"""The calibrations users compare against, from the same underwater views:

- (a) ``pinhole_underwater``: pinhole + Brown distortion fitted directly to the underwater images
  (seeds 001 and 002: the refraction is absorbed into focal length and distortion; right only near
  the distances of the boards);
- (b) the in-air calibration used underwater as it is: ``AirCalibration.rig()``.

Both are StereoRigs without housings, so the same triangulation and reports apply to them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError
from ..geometry.camera import PinholeCamera
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig


@dataclass(frozen=True)
class PinholeBaseline:
    """Baseline (a): the rig, reprojection RMS per camera and of the stereo fit (px), and the
    water/air focal ratio per camera ([2] Table II; ~n_water for a flat port)."""

    rig: StereoRig
    rms_left_px: float
    rms_right_px: float
    rms_stereo_px: float
    focal_ratio: tuple[float, float]


def pinhole_underwater(views, image_size, air_left: PinholeCamera, air_right: PinholeCamera,
                       n_water: float = 1.34) -> PinholeBaseline:
    """Fit baseline (a) with OpenCV (5 distortion coefficients), starting from the in-air
    intrinsics with the focal lengths scaled by ``n_water`` (the housing's magnification: the water
    index for a flat port, about 1 for a dome)."""
    import cv2

    if len(views) < 3:
        raise CalibrationError(f"{len(views)} view(s): the pinhole baseline needs at least 3")
    obj = [v.object_points.astype(np.float32) for v in views]
    cams, rms = [], []
    for side, air in (("left", air_left), ("right", air_right)):
        pts = [getattr(v, side).astype(np.float32).reshape(-1, 1, 2) for v in views]
        K0 = air.K.copy()
        K0[0, 0] *= n_water
        K0[1, 1] *= n_water
        try:
            err, K, dist, _, _ = cv2.calibrateCamera(obj, pts, tuple(image_size), K0, np.zeros(5),
                                                     flags=cv2.CALIB_USE_INTRINSIC_GUESS)
        except cv2.error as e:
            raise CalibrationError(f"{side}: OpenCV could not fit the pinhole baseline ({e.err})") from None
        cams.append(PinholeCamera(K=K, image_size=tuple(image_size), dist=dist.ravel()[:5]))
        rms.append(float(err))
    pl = [v.left.astype(np.float32).reshape(-1, 1, 2) for v in views]
    pr = [v.right.astype(np.float32).reshape(-1, 1, 2) for v in views]
    try:
        err, _, _, _, _, R, T, _, _ = cv2.stereoCalibrate(
            obj, pl, pr, cams[0].K.copy(), cams[0].dist[:5].copy(), cams[1].K.copy(), cams[1].dist[:5].copy(),
            tuple(image_size), flags=cv2.CALIB_FIX_INTRINSIC)
    except cv2.error as e:
        raise CalibrationError(f"OpenCV could not fit the pinhole baseline's stereo pose ({e.err})") from None
    rig = StereoRig(left=RefractiveCamera(pinhole=cams[0]), right=RefractiveCamera(pinhole=cams[1]),
                    R=R, T=T.ravel(), metadata={"calibration": "baseline (a): pinhole fitted underwater"})
    ratio = (cams[0].fx / air_left.fx, cams[1].fx / air_right.fx)
    return PinholeBaseline(rig, rms[0], rms[1], float(err), ratio)
