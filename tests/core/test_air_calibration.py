"""Detection of a stereo set as calibration views, and the in-air calibration: synthetic ground
truth (rendered boards, projected corners) and OpenCV's sample stereo set (UWSTEREO_REAL_DATA)."""

import cv2
import numpy as np
import pytest

from uw_stereo_addon import PinholeCamera, RefractiveCamera, StereoRig
from uw_stereo_addon.calibration.air import calibrate_air
from uw_stereo_addon.calibration.observations import DetectionResult, detect_image, detect_set
from uw_stereo_addon.errors import CalibrationError
from uw_stereo_addon.geometry.poses import rotation_from_axis_angle
from uw_stereo_addon.imaging.detection import Detection
from uw_stereo_addon.imaging.imagesets import ImageSetError, pair_by_pattern, read_stereo_set
from uw_stereo_addon.imaging.synthetic import sample_poses
from uw_stereo_addon.imaging.targets import Chessboard, CircleGrid, TwoPlane

BOARD = Chessboard(cols=9, rows=6, square_m=0.040)


# ---------------------------------------------------------------------- rendered boards
def _texture(dark, size, supersample=4):
    """Grey texture (h, w) uint8-range float32 of ``dark(u, v)`` over pixel-EDGE coordinates
    (the top-left pixel spans [0, 1]^2), antialiased by supersampling."""
    w, h = size
    v, u = (np.mgrid[0:h * supersample, 0:w * supersample] + 0.5) / supersample
    fine = np.where(dark(u, v), 30.0, 225.0).astype(np.float32)
    return cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA)


def _chessboard_texture(board, square_px):
    """The board as the Chessboard mesh draws it, and its inner corners (N, 2) in OpenCV pixels."""
    m = board.margin_squares

    def dark(u, v):
        c, r = np.floor(u / square_px).astype(int) - m, np.floor(v / square_px).astype(int) - m
        return (r >= 0) & (r <= board.rows) & (c >= 0) & (c <= board.cols) & ((r + c) % 2 == 0)

    tex = _texture(dark, ((board.cols + 1 + 2 * m) * square_px, (board.rows + 1 + 2 * m) * square_px))
    return tex, (board.points[:, :2] / board.square_m + m + 1) * square_px - 0.5


def _circle_texture(grid, spacing_px):
    def dark(u, v):
        cu, cv = (np.floor(u / spacing_px) + 0.5) * spacing_px, (np.floor(v / spacing_px) + 0.5) * spacing_px
        inside = (u >= spacing_px) & (u < (grid.cols + 1) * spacing_px) & \
                 (v >= spacing_px) & (v < (grid.rows + 1) * spacing_px)
        return inside & (np.hypot(u - cu, v - cv) < spacing_px / 4)

    tex = _texture(dark, ((grid.cols + 2) * spacing_px, (grid.rows + 2) * spacing_px))
    return tex, (grid.points[:, :2] / grid.spacing_m + 1.5) * spacing_px - 0.5


def _place(tex, points, size, angle_deg, scale, offset, seed=0):
    """``tex`` warped by an affine map into an image of ``size`` (w, h), blurred and noisy (uint8),
    and where ``points`` (N, 2) land (an affine map moves blob centroids and corners exactly)."""
    a = np.radians(angle_deg)
    A = scale * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ np.array([[1.0, 0.08], [0.0, 0.95]])
    M = np.hstack([A, np.asarray(offset, dtype=float)[:, None]])
    image = cv2.GaussianBlur(cv2.warpAffine(tex, M, size, flags=cv2.INTER_LINEAR, borderValue=225), (0, 0), 1.0)
    image = image + np.random.default_rng(seed).normal(0, 2, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8), points @ A.T + offset


def _error_px(found, truth):
    """Largest distance (px) between found and true points, either order (the 180 deg ambiguity:
    findChessboardCornersSB returns our boards' corners last to first)."""
    return min(np.linalg.norm(found - truth, axis=1).max(), np.linalg.norm(found[::-1] - truth, axis=1).max())


def test_large_images_detected_small_then_refined():
    tex, corners = _chessboard_texture(BOARD, 40)
    image, truth = _place(tex, corners, (2400, 1800), 20, 2.0, (900, 400))
    found = detect_image(image, BOARD, max_detect_px=800)  # detected at 800x600, refined at full size
    assert len(found.ids) == 54
    assert _error_px(found.pixels, truth) < 0.1

    grid = CircleGrid(cols=7, rows=5, spacing_m=0.04)
    tex, centres = _circle_texture(grid, 40)
    image, truth = _place(tex, centres, (2400, 1800), -15, 2.2, (700, 600))
    found = detect_image(image, grid, max_detect_px=800)  # not refined: only scaled back
    assert len(found.ids) == 35
    assert _error_px(found.pixels, truth) < 0.1  # a wrong pixel-centre convention would be 1 px off


def test_detect_set_in_order_with_a_pool(tmp_path):
    tex, corners = _chessboard_texture(BOARD, 30)
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
    for k, angle in enumerate((10, -25, 40)):
        for side, dx in (("left", 0), ("right", -120)):
            image, _ = _place(tex, corners, (1600, 1200), angle, 1.7, (500 + dx + 60 * k, 300), seed=k)
            cv2.imwrite(str(tmp_path / side / f"{k}.png"), image)
    cv2.imwrite(str(tmp_path / "left" / "3.png"), image)
    cv2.imwrite(str(tmp_path / "right" / "3.png"), np.full((1200, 1600), 200, np.uint8))  # no board
    stereo_set = read_stereo_set(tmp_path)
    pooled = detect_set(stereo_set, BOARD, max_detect_px=800, processes=2)
    single = detect_set(stereo_set, BOARD, max_detect_px=800, processes=1)
    assert [(s.name, s.side, s.status, s.n_points) for s in pooled.statuses] == [
        (f"{k}.png", side, "found", 54) for k in range(3) for side in ("left", "right")] + [
        ("3.png", "left", "found", 54), ("3.png", "right", "not found", 0)]
    assert [v.name for v in pooled.left_views] == ["0.png", "1.png", "2.png", "3.png"]
    assert [v.name for v in pooled.stereo_views] == [v.name for v in pooled.right_views] == ["0.png", "1.png", "2.png"]
    for a, b in zip(pooled.left_views + pooled.right_views, single.left_views + single.right_views):
        np.testing.assert_array_equal(a.pixels, b.pixels)
    # a file that fails to decode in a worker is named (the header was fine, so the set read)
    data = (tmp_path / "right" / "1.png").read_bytes()
    (tmp_path / "right" / "1.png").write_bytes(data[:len(data) // 2])
    with pytest.raises(ImageSetError, match=r"right/1.png: not a readable image"):
        detect_set(stereo_set, BOARD, max_detect_px=800, processes=2)


def test_views_statuses_and_right_order_made_to_agree():
    pts = np.random.default_rng(1).uniform(0, 500, (54, 2))
    full = Detection(pts, np.arange(54))
    reversed_right = Detection(pts[::-1] + (-80.0, 0.0), np.arange(54))
    partial = Detection(pts[10:20], np.arange(10, 20))
    few = Detection(pts[:5], np.arange(5))
    none = Detection(np.zeros((0, 2)), np.zeros(0, dtype=int))
    result = DetectionResult.from_detections(BOARD, (640, 480), ["a", "b", "c"], [full, full, few],
                                             [reversed_right, partial, none])
    assert [(s.name, s.side, s.status, s.n_points) for s in result.statuses] == [
        ("a", "left", "found", 54), ("a", "right", "found", 54), ("b", "left", "found", 54),
        ("b", "right", "partial", 10), ("c", "left", "partial", 5), ("c", "right", "not found", 0)]
    # pair a: the right corners came last to first; they are put in the left image's order
    a = result.stereo_views[0]
    np.testing.assert_array_equal(a.right, pts + (-80.0, 0.0))
    np.testing.assert_array_equal(result.right_views[0].pixels, a.right)
    # pair b: only the 10 common points; pair c: too few points for any view
    b = result.stereo_views[1]
    np.testing.assert_array_equal(b.ids, np.arange(10, 20))
    np.testing.assert_array_equal(b.left, pts[10:20])
    np.testing.assert_array_equal(b.object_points, BOARD.points[10:20])
    assert [v.name for v in result.stereo_views] == ["a", "b"]
    assert [v.name for v in result.left_views] == ["a", "b"] and [v.name for v in result.right_views] == ["a", "b"]


# ---------------------------------------------------------------------- synthetic calibration
LEFT = PinholeCamera(K=[[1400.0, 0, 805.3], [0, 1402.0, 596.1], [0, 0, 1]], image_size=(1600, 1200),
                     dist=(-0.12, 0.08, 0.0008, -0.0005, -0.02))
RIGHT = PinholeCamera(K=[[1390.0, 0, 792.4], [0, 1391.0, 603.7], [0, 0, 1]], image_size=(1600, 1200),
                      dist=(-0.10, 0.05, -0.0004, 0.0006, 0.0))
RIG = StereoRig(left=RefractiveCamera(pinhole=LEFT), right=RefractiveCamera(pinhole=RIGHT),
                R=rotation_from_axis_angle([0.01, -0.03, 0.005]), T=[-0.25, 0.003, -0.002])


def _synthetic_detections(n_views=12, noise_px=0.1, seed=0):
    """The board at ``n_views`` poses seen whole by both cameras, its corners projected exactly and
    ``noise_px`` of Gaussian noise added; and the poses."""
    rng = np.random.default_rng(seed)
    poses = sample_poses(RIG, BOARD.outline, n_views, depth_range_m=(0.45, 0.9), max_tilt_deg=60, seed=seed)
    left, right = [], []
    for pose in poses:
        X = pose.apply(BOARD.points)
        for cam, pts, out in ((LEFT, X, left), (RIGHT, RIG.right_from_left(X), right)):
            out.append(Detection(cam.project(pts) + rng.normal(0, noise_px, (len(pts), 2)), np.arange(len(pts))))
    names = [f"{k:02d}" for k in range(n_views)]
    return DetectionResult.from_detections(BOARD, LEFT.image_size, names, left, right), poses


def test_synthetic_calibration_recovers_the_rig():
    detections, poses = _synthetic_detections()
    cal = calibrate_air(detections)
    for est, true, std in ((cal.left, LEFT, cal.std_left), (cal.right, RIGHT, cal.std_right)):
        for name in ("fx", "fy", "cx", "cy"):
            # 12 views at 0.1 px: sigma ~0.7-1 px (a Monte Carlo agrees), so not within 0.5 px
            error = abs(getattr(est, name) - getattr(true, name))
            assert error < 4 * std[name] and 0 < std[name] < 1.2, (name, error, std[name])
    assert np.linalg.norm(cal.T - RIG.T) < 1e-3
    assert np.degrees(np.arccos((np.trace(cal.R @ RIG.R.T) - 1) / 2)) < 0.1  # 1 px of cx is 0.04 deg
    for rms in (cal.rms_left_px, cal.rms_right_px, cal.rms_stereo_px):  # 0.1 px per coordinate
        assert 0.12 < rms < 0.16
    assert set(cal.view_rms_left_px) == set(cal.view_rms_right_px) == {f"{k:02d}" for k in range(12)}
    for pose, name in zip(poses, sorted(cal.board_poses)):
        assert np.abs(cal.board_poses[name].t - pose.t).max() < 2e-3
        assert np.abs(cal.board_poses[name].R - pose.R).max() < 2e-3
    rig = cal.rig()
    assert rig.left.port is None and rig.right.port is None
    assert rig.left.pinhole.equals(cal.left) and rig.baseline_m == pytest.approx(cal.baseline_m)
    assert list(cal.std_left) == ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]


def test_flat_target_off_z0_and_a_3d_target():
    grid = CircleGrid(cols=7, rows=5, spacing_m=0.06)  # centres at z = -0.1 mm (disks float in front)
    poses = sample_poses(RIG, grid.outline, 6, depth_range_m=(0.6, 1.0), max_tilt_deg=50, seed=3)
    views = [pose.apply(grid.points) for pose in poses]
    ids = np.arange(len(grid.points))
    detections = DetectionResult.from_detections(
        grid, LEFT.image_size, list("abcdef"), [Detection(LEFT.project(X), ids) for X in views],
        [Detection(RIGHT.project(RIG.right_from_left(X)), ids) for X in views])
    cal = calibrate_air(detections)  # noise-free: exact
    assert cal.rms_left_px < 1e-3 and np.linalg.norm(cal.T - RIG.T) < 1e-6
    for name, pose in zip("abcdef", poses):
        np.testing.assert_allclose(cal.board_poses[name].t, pose.t, atol=1e-6)
    twoplane = DetectionResult(target=TwoPlane(cols=9, rows=6, square_m=0.04), image_size=LEFT.image_size,
                               stereo_views=(), left_views=(), right_views=(), statuses=())
    with pytest.raises(CalibrationError, match="needs a flat target"):
        calibrate_air(twoplane)


def test_distortion_models_and_fixed_parameters():
    detections, _ = _synthetic_detections(n_views=8)
    cal = calibrate_air(detections, dist_coeffs=8, fix=("k4", "k5", "k6", "principal_point"))
    assert len(cal.std_left) == 12 and cal.std_left["k4"] == 0.0 and cal.std_left["cx"] == 0.0
    assert cal.left.cx == pytest.approx(799.5) and np.all(cal.left.dist[5:] == 0)
    cal = calibrate_air(detections, dist_coeffs=4, fix=("tangential",))
    assert list(cal.std_left)[-1] == "p2" and np.all(cal.left.dist[2:] == 0)
    cal = calibrate_air(detections, fix=("aspect_ratio",))
    assert cal.left.fx == pytest.approx(cal.left.fy)


def test_calibration_errors():
    detections, _ = _synthetic_detections(n_views=4)
    two = DetectionResult(target=BOARD, image_size=detections.image_size, stereo_views=detections.stereo_views,
                          left_views=detections.left_views[:2], right_views=detections.right_views,
                          statuses=detections.statuses)
    with pytest.raises(CalibrationError, match=r"left: 2 usable view\(s\); at least 3 are needed for Zhang's"):
        calibrate_air(two)
    two = DetectionResult(target=BOARD, image_size=detections.image_size, stereo_views=detections.stereo_views[:2],
                          left_views=detections.left_views, right_views=detections.right_views,
                          statuses=detections.statuses)
    with pytest.raises(CalibrationError, match=r"stereo: 2 usable view\(s\); at least 3"):
        calibrate_air(two)
    left = list(detections.left_views)
    pixels = left[1].pixels.copy()
    pixels[3] = np.nan
    left[1] = type(left[1])(name=left[1].name, ids=left[1].ids, object_points=left[1].object_points, pixels=pixels)
    bad = DetectionResult(target=BOARD, image_size=detections.image_size, stereo_views=detections.stereo_views,
                          left_views=tuple(left), right_views=detections.right_views, statuses=detections.statuses)
    with pytest.raises(CalibrationError, match="left view 01: NaN or infinite"):
        calibrate_air(bad)
    with pytest.raises(CalibrationError, match="dist_coeffs: expected 0, 4, 5 or 8"):
        calibrate_air(detections, dist_coeffs=6)
    with pytest.raises(CalibrationError, match="fix: expected a list of names"):
        calibrate_air(detections, fix=("k7",))
    with pytest.raises(CalibrationError, match="fix: expected a list of names"):
        calibrate_air(detections, fix="k3")


# ---------------------------------------------------------------------- real data
@pytest.mark.slow
def test_opencv_sample_stereo_set(real_data):
    """OpenCV's samples/data left01..right14 (13 pairs, 640x480, 9x6 corners; 30 mm squares as in
    Bouguet's toolbox example): our calibration equals OpenCV called directly on our corners."""
    stereo_set = pair_by_pattern(real_data / "opencv_stereo_chessboard_9x6")
    assert stereo_set.names == tuple(f"{k:02d}.jpg" for k in (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14))
    assert stereo_set.image_size == (640, 480)
    detections = detect_set(stereo_set, Chessboard(cols=9, rows=6, square_m=0.030))
    assert all(s.status == "found" for s in detections.statuses)
    assert len(detections.stereo_views) == 13
    cal = calibrate_air(detections)

    size = stereo_set.image_size
    for side, camera, std, rms in (("left", cal.left, cal.std_left, cal.rms_left_px),
                                   ("right", cal.right, cal.std_right, cal.rms_right_px)):
        views = getattr(detections, f"{side}_views")
        rms_cv, K, dist, *_ = cv2.calibrateCamera([v.object_points.astype(np.float32) for v in views],
                                                  [v.pixels.astype(np.float32) for v in views], size, None, None)
        assert rms == pytest.approx(rms_cv, rel=0.01)
        values = dict(zip(std, [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *dist.ravel()]))
        ours = dict(zip(std, [camera.fx, camera.fy, camera.cx, camera.cy, *camera.dist[:5]]))
        for name, sigma in std.items():
            assert abs(ours[name] - values[name]) <= sigma, (side, name)
    assert cal.rms_left_px < 0.6
    views = detections.stereo_views
    rms_cv, *_, R, T, _, _ = cv2.stereoCalibrate(
        [v.object_points.astype(np.float32) for v in views], [v.left.astype(np.float32) for v in views],
        [v.right.astype(np.float32) for v in views], cal.left.K.copy(), cal.left.dist[:5].copy(),
        cal.right.K.copy(), cal.right.dist[:5].copy(), size, flags=cv2.CALIB_FIX_INTRINSIC)
    assert cal.rms_stereo_px == pytest.approx(rms_cv, rel=0.01)
    assert np.abs(cal.T - T.ravel()).max() < 1e-4
    assert 530 < cal.left.fx < 540 and 95e-3 < cal.baseline_m < 105e-3  # about 3.3 squares
