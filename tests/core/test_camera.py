"""PinholeCamera: projection against OpenCV, exact undistortion, shapes and input errors."""

import cv2
import numpy as np
import pytest

from uw_stereo_addon import CameraModelError, PinholeCamera, ShapeError

K = [[1400.0, 0.0, 799.5], [0.0, 1380.0, 599.5], [0.0, 0.0, 1.0]]
DISTORTIONS = [
    (),
    (-0.12, 0.05, 0.0008, -0.0005, 0.01),
    (0.2, -0.4, 0.001, 0.002, 0.15, 0.1, -0.05, 0.02),  # rational model
    (-0.3, 0.1, 0.0, 0.0),
]


@pytest.mark.parametrize("dist", DISTORTIONS)
def test_project_matches_cv2(dist, rng):
    cam = PinholeCamera(K=K, image_size=(1600, 1200), dist=dist)
    X = rng.uniform([-0.5, -0.4, 1.0], [0.5, 0.4, 3.0], (500, 3))
    ours = cam.project(X)
    theirs, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), np.array(K), np.array(dist) if dist else None)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("dist", DISTORTIONS)
def test_undistort_is_exact_inverse(dist, rng):
    cam = PinholeCamera(K=K, image_size=(1600, 1200), dist=dist)
    # normalised coordinates covering the whole image (and its corners)
    xy = cam.pixels_to_normalized(cam.pixel_grid(25.0))
    back, ok = cam.undistort_normalized(cam.distort(xy))
    assert ok.all()
    assert np.abs(back - xy).max() < 1e-12
    # and the other way: distorted image positions -> undistorted -> distorted
    xd = cam.pixels_to_normalized(cam.pixel_grid(25.0))
    und, ok = cam.undistort_normalized(xd)
    assert ok.all()
    assert np.abs(cam.distort(und) - xd).max() < 1e-12


def test_undistort_beats_opencv_iterations():
    """OpenCV's undistortPoints uses a fixed number of iterations; ours is exact to 1e-9."""
    cam = PinholeCamera(K=K, image_size=(1600, 1200), dist=(-0.35, 0.15, 0.001, 0.001, 0.0))
    px = cam.pixel_grid(100.0).reshape(-1, 2)
    ours = cam.undistort_points(px)
    xy = cam.pixels_to_normalized(ours)
    assert np.abs(cam.normalized_to_pixels(cam.distort(xy)) - px).max() < 1e-9
    cv = cv2.undistortPoints(px.reshape(-1, 1, 2), np.array(K), np.array(cam.dist[:5]), P=np.array(K)).reshape(-1, 2)
    cv_back = cam.normalized_to_pixels(cam.distort(cam.pixels_to_normalized(cv)))
    assert np.abs(cv_back - px).max() > 1e-6  # OpenCV's approximation is visibly worse in the corners


def test_backproject_project_round_trip(rng):
    cam = PinholeCamera(K=K, image_size=(1600, 1200), dist=DISTORTIONS[1])
    px = cam.pixel_grid(40.0)
    rays = cam.backproject(px)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-15)
    depth = rng.uniform(0.2, 20.0, px.shape[:-1])
    assert np.abs(cam.project(rays * depth[..., None]) - px).max() < 1e-9


def test_skew_and_pixel_centre_convention():
    cam = PinholeCamera(K=[[1000.0, 5.0, 10.0], [0.0, 1000.0, 20.0], [0.0, 0.0, 1.0]], image_size=(21, 41))
    np.testing.assert_allclose(cam.project([0.0, 0.0, 2.0]), [10.0, 20.0])
    np.testing.assert_allclose(cam.project([0.002, 0.002, 2.0]), [10.0 + 1.0 + 0.005, 21.0])
    np.testing.assert_allclose(cam.pixels_to_normalized(cam.normalized_to_pixels([0.3, -0.2])), [0.3, -0.2])
    assert cam.in_image([[-0.5, -0.5], [20.5, 40.5]]).all()
    assert not cam.in_image([[-0.51, 0.0], [0.0, 40.51]]).any()


def test_broadcasting_shapes():
    cam = PinholeCamera(K=K, image_size=(1600, 1200), dist=DISTORTIONS[1])
    X = np.ones((2, 3, 4, 3))
    assert cam.project(X).shape == (2, 3, 4, 2)
    assert cam.backproject(np.zeros((5, 2))).shape == (5, 3)
    assert cam.project([0.1, 0.2, 1.0]).shape == (2,)
    assert np.isnan(cam.project([0.0, 0.0, -1.0])).all()


@pytest.mark.parametrize("kwargs, match", [
    (dict(K=np.eye(2), image_size=(10, 10)), "K: expected a 3x3"),
    (dict(K=[[0, 0, 5], [0, 100, 5], [0, 0, 1]], image_size=(10, 10)), "focal lengths must be positive"),
    (dict(K=[[100, 0, 5], [0, 100, 5], [0, 0, 2]], image_size=(10, 10)), "K: expected"),
    (dict(K=[[100, 0, np.nan], [0, 100, 5], [0, 0, 1]], image_size=(10, 10)), "K: contains NaN"),
    (dict(K=K, image_size=(0, 10)), "image_size"),
    (dict(K=K, image_size=(10.5, 10)), "image_size"),
    (dict(K=K, image_size=(10, 10), dist=(1, 2, 3)), "dist: expected 0, 4, 5 or 8"),
    (dict(K=K, image_size=(10, 10), dist=(np.inf, 0, 0, 0)), "dist: contains NaN"),
])
def test_invalid_camera(kwargs, match):
    with pytest.raises(CameraModelError, match=match):
        PinholeCamera(**kwargs)


def test_wrong_shapes_name_the_argument():
    cam = PinholeCamera(K=K, image_size=(1600, 1200))
    with pytest.raises(ShapeError, match="points_cam: expected an array of shape"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(ShapeError, match="pixels"):
        cam.backproject(np.zeros(3))


def test_camera_is_immutable():
    cam = PinholeCamera(K=K, image_size=(1600, 1200))
    with pytest.raises(ValueError):
        cam.K[0, 0] = 1.0
