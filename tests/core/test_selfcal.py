"""Baseline (c), self-calibration with a known baseline, on synthetic images of a textured plane
seen by an in-air pinhole rig (the images are exact homographies of one texture)."""

import numpy as np
import pytest

from uw_stereo_addon.calibration.selfcal import self_calibrate
from uw_stereo_addon.errors import CalibrationError
from uw_stereo_addon.geometry.camera import PinholeCamera
from uw_stereo_addon.geometry.poses import rotation_from_axis_angle
from uw_stereo_addon.geometry.refractive import RefractiveCamera
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import read_stereo_set
from uw_stereo_addon.rectification.images import write_image


def texture(rng, size=1024):
    import cv2

    noise = rng.random((size // 16, size // 16)).astype(np.float32)
    coarse = cv2.resize(noise, (size, size), interpolation=cv2.INTER_CUBIC)
    fine = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), 1.5)
    return np.clip((0.6 * coarse + 0.8 * fine) * 200, 0, 255).astype(np.uint8)


def plane_image(tex, K, R, t, size, plane_m=1.2):
    """The image (pinhole K, pose X_cam = R X_plane + t) of the texture covering [0, plane_m]^2 at z=0."""
    import cv2

    s = plane_m / tex.shape[0]
    to_plane = np.array([[s, 0, -plane_m / 2], [0, s, -plane_m / 2], [0, 0, 1.0]])  # texel -> plane (x, y, 1)
    H = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ to_plane
    return cv2.warpPerspective(tex, H, size, flags=cv2.INTER_LINEAR)


@pytest.fixture(scope="module")
def synthetic_set(tmp_path_factory):
    rng = np.random.default_rng(3)
    folder = tmp_path_factory.mktemp("selfcal")
    cam = PinholeCamera(K=[[620.0, 0.0, 319.5], [0.0, 620.0, 239.5], [0.0, 0.0, 1.0]], image_size=(640, 480))
    yaw = np.radians(4.0)
    R = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    rig = StereoRig(left=RefractiveCamera(pinhole=cam), right=RefractiveCamera(pinhole=cam), R=R, T=[-0.2, 0.0, 0.0])
    tex = texture(rng)
    for side in ("left", "right"):
        (folder / side).mkdir()
    for k in range(7):
        axis = rng.normal(size=3)
        Rp = rotation_from_axis_angle(axis / np.linalg.norm(axis) * np.radians(rng.uniform(15, 35)))
        tp = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(1.0, 1.6)])
        write_image(folder / "left" / f"{k}.png", plane_image(tex, cam.K, Rp, tp, (640, 480)))
        write_image(folder / "right" / f"{k}.png", plane_image(tex, cam.K, R @ Rp, R @ tp + rig.T, (640, 480)))
    return read_stereo_set(folder), rig


def test_self_calibration_recovers_focal_length_and_pose(synthetic_set):
    images, truth = synthetic_set
    cal = self_calibrate(images, truth.baseline_m)
    assert cal.pairs_used >= 5 and cal.points > 500 and cal.rms_px < 0.5
    for side in ("left", "right"):
        assert cal.parameters[f"{side}.f"] == pytest.approx(620.0, rel=0.02)
    assert cal.rig.baseline_m == pytest.approx(0.2, rel=1e-9)
    np.testing.assert_allclose(cal.rig.T / 0.2, [-1.0, 0.0, 0.0], atol=0.02)
    angle = np.degrees(np.arccos(np.clip((np.trace(cal.rig.R @ truth.R.T) - 1) / 2, -1, 1)))
    assert angle < 0.3


def test_self_calibration_needs_a_baseline_and_pairs(synthetic_set):
    images, _ = synthetic_set
    with pytest.raises(CalibrationError, match="measured baseline"):
        self_calibrate(images, 0.0)
    one = type(images)(names=images.names[:1], left_paths=images.left_paths[:1], right_paths=images.right_paths[:1],
                       image_size=images.image_size)
    with pytest.raises(CalibrationError, match="at least 2 are needed"):
        self_calibrate(one, 0.2)
