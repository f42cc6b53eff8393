"""Synthetic stereo scenes: target poses that both cameras see, spread over the image, and the
exact ground truth of what they image.

A pose is ``left_from_target`` (R (3, 3), t (3,) metres): X_left = R @ X_target + t, where
X_left is in the left camera (rig) frame.
"""

from __future__ import annotations

import numpy as np

from ..errors import UWStereoError
from ..geometry.poses import Pose, rotation_from_axis_angle
from ..geometry.rig import StereoRig


def visible_in_both(rig: StereoRig, points_left: np.ndarray, margin_px: float = 0.0) -> bool:
    """True if every point (N, 3, left frame) images validly in both cameras, ``margin_px`` inside
    the image border."""
    for cam, pts in ((rig.left, points_left), (rig.right, rig.right_from_left(points_left))):
        proj = cam.project(pts)
        if not proj.valid.all():
            return False
        w, h = cam.image_size
        q = proj.pixels
        if (q.min(axis=0) < margin_px - 0.5).any() or q[:, 0].max() > w - 0.5 - margin_px or \
                q[:, 1].max() > h - 0.5 - margin_px:
            return False
    return True


def faces_both(pose: Pose, target_centre: np.ndarray, camera_centres: np.ndarray,
               max_angle_deg: float = 75.0) -> bool:
    """True if the printed side (the target's -z) faces every camera centre (K, 3, left frame) at no
    more than ``max_angle_deg`` from its normal."""
    normal = -pose.R[:, 2]
    to_cams = camera_centres - target_centre
    cos = (to_cams @ normal) / np.linalg.norm(to_cams, axis=1)
    return bool(np.all(cos >= np.cos(np.radians(max_angle_deg))))


def sample_poses(rig: StereoRig, outline_points: np.ndarray, n: int, *, depth_range_m=(1.0, 2.5),
                 max_tilt_deg: float = 40.0, margin_px: float = 10.0, seed: int = 0,
                 max_tries: int = 2000) -> list[Pose]:
    """``n`` random target poses, each with every outline point (M, 3, target frame) visible in
    both cameras, ``margin_px`` inside the border, its printed side facing both. The target centre
    is aimed at the cells of a grid over the left image in a random order, every cell once before
    any twice (coverage of the whole image, as a careful user does; a cell that the right camera
    cannot share is given up for a random aim after a quarter of the tries), at a depth
    drawn uniformly from ``depth_range_m`` (along the left optical axis), tilted up to
    ``max_tilt_deg`` about a random in-plane axis and rolled at random. Deterministic for a seed."""
    rng = np.random.default_rng(seed)
    lo, hi = depth_range_m
    if not (0 < lo <= hi):
        raise UWStereoError(f"depth_range_m: expected 0 < near <= far, got {depth_range_m}")
    w, h = rig.left.image_size
    grid = max(1, int(np.ceil(np.sqrt(n))))
    cells = np.concatenate([rng.permutation(grid * grid) for _ in range(-(-n // (grid * grid)))])
    centre = outline_points.mean(axis=0)
    camera_centres = np.array([np.zeros(3), rig.left_from_right(np.zeros(3))])
    poses = []
    for k in range(n):
        cx, cy = (cells[k] % grid + 0.5) / grid, (cells[k] // grid + 0.5) / grid
        for attempt in range(max_tries):
            if attempt == max_tries // 4:  # a cell the other camera cannot see: aim anywhere instead
                cx, cy, grid_here = 0.5, 0.5, 1
            elif attempt == 0:
                grid_here = grid
            u = np.array([(cx + rng.uniform(-0.5, 0.5) / grid_here) * w,
                          (cy + rng.uniform(-0.5, 0.5) / grid_here) * h])
            ray = rig.left.backproject(u)
            depth = rng.uniform(lo, hi)
            s = (depth - ray.origins[2]) / ray.directions[2]
            target_centre = ray.origins + s * ray.directions
            axis = rng.normal(size=2)
            tilt = np.radians(rng.uniform(0, max_tilt_deg))
            R = rotation_from_axis_angle([*(axis / np.linalg.norm(axis) * tilt), 0.0]) @ \
                rotation_from_axis_angle([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
            pose = Pose(R, target_centre - R @ centre)
            if faces_both(pose, target_centre, camera_centres) and \
                    visible_in_both(rig, pose.apply(outline_points), margin_px):
                poses.append(pose)
                break
        else:
            raise UWStereoError(
                f"no pose found for target {k + 1} of {n} visible in both cameras at {lo}-{hi} m after "
                f"{max_tries} tries: the target is too large for the common field of view at that depth")
    return poses


def distortion_canvas(pinhole, *, margin_px: int = 3):
    """How to render a distorted image with a renderer that only knows undistorted pinholes.

    Render the undistorted pinhole (same K) on a larger canvas that covers where every pixel of the
    distorted image comes from, then remap. Returns ``(canvas, map_x, map_y)``: canvas = (width,
    height, x0, y0) px, the canvas's top-left pixel centre being the pixel (x0, y0) of the
    undistorted image; maps (h, w) float32 for ``cv2.remap(canvas_image, map_x, map_y, ...)``
    giving the distorted image (w, h = the camera's image size).
    """
    grid = pinhole.pixel_grid(1.0)
    xy, ok = pinhole.undistort_normalized(pinhole.pixels_to_normalized(grid))
    if not ok.all():
        raise UWStereoError("the lens distortion cannot be inverted over the whole image; check the coefficients")
    source = pinhole.normalized_to_pixels(xy)  # positions in the undistorted image
    x0 = int(np.floor(source[..., 0].min())) - margin_px
    y0 = int(np.floor(source[..., 1].min())) - margin_px
    x1 = int(np.ceil(source[..., 0].max())) + margin_px
    y1 = int(np.ceil(source[..., 1].max())) + margin_px
    canvas = (x1 - x0 + 1, y1 - y0 + 1, float(x0), float(y0))
    return canvas, (source[..., 0] - x0).astype(np.float32), (source[..., 1] - y0).astype(np.float32)
