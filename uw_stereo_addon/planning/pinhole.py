"""What a pinhole-absorbed calibration of a refractive rig gets wrong, before the dive.

The rig is "calibrated" the way most field tools do it: pinhole + Brown distortion fitted to
underwater board views (calibration.baselines.pinhole_underwater). Here the views are simulated:
a chessboard at ``views`` poses over ``depth_range_m`` (imaging.synthetic.sample_poses), its corners
projected EXACTLY through the housings. Triangulating the exact pixels of a point with that pinhole
rig then gives where the field tool would put it; the difference is its systematic error (no noise
in it: it is what refraction costs a pinhole model, right near the boards and wrong elsewhere).
"""

from __future__ import annotations

import numpy as np

from ..calibration.baselines import pinhole_underwater
from ..calibration.observations import StereoView
from ..errors import ValueRangeError
from ..geometry.refractive import paraxial_magnification
from ..geometry.rig import StereoRig
from ..imaging.synthetic import sample_poses
from ..imaging.targets import Chessboard
from ..reconstruction.triangulation import triangulate_midpoint

#: the board of the simulated pinhole calibration: 9 x 6 inner corners, 40 mm squares
BOARD = Chessboard(cols=9, rows=6, square_m=0.04)


def simulated_views(rig: StereoRig, poses, target=BOARD, name: str = "view") -> list[StereoView]:
    """Stereo views of ``target`` at ``poses`` (left_from_target), its points projected exactly."""
    views = []
    for k, pose in enumerate(poses):
        X = pose.apply(target.points)
        left = rig.left.project(X).pixels
        right = rig.right.project(rig.right_from_left(X)).pixels
        views.append(StereoView(name=f"{name} {k + 1}", ids=np.arange(len(X)), object_points=target.points,
                                left=left, right=right))
    return views


def pinhole_absorbed_rig(rig: StereoRig, *, depth_range_m=(1.0, 2.0), views: int = 15, seed: int = 0) -> StereoRig | None:
    """The pinhole-absorbed calibration of ``rig`` from ``views`` simulated board views at
    ``depth_range_m`` (m along the left optical axis), or None for a rig in air (nothing to absorb)."""
    if rig.left.port is None and rig.right.port is None:
        return None
    lo, hi = depth_range_m
    if not (0 < lo <= hi):
        raise ValueRangeError(f"pinhole calibration range: expected 0 < near <= far metres, got {depth_range_m}")
    if views < 3:
        raise ValueRangeError(f"pinhole calibration views: expected at least 3, got {views}")
    poses = sample_poses(rig, BOARD.outline, views, depth_range_m=(lo, hi), max_tilt_deg=40.0, seed=seed)
    magnification = paraxial_magnification(rig.left.port or rig.right.port)  # ~n_water flat, ~1 dome
    return pinhole_underwater(simulated_views(rig, poses), rig.left.image_size, rig.left.pinhole, rig.right.pinhole,
                              n_water=magnification).rig


def pinhole_points(pinhole_rig: StereoRig, pixels: np.ndarray) -> np.ndarray:
    """Where ``pinhole_rig`` triangulates the pixel pairs (N, 4) (left x, y, right x, y): (N, 3) m."""
    return triangulate_midpoint(pinhole_rig, pixels[:, :2], pixels[:, 2:])[0]
