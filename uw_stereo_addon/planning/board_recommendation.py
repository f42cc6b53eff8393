"""Board poses to add to a planned calibration until the port distance is pinned down to a target.

The candidates are boards centred on the rig's axis at a grid of depths (m along the left optical
axis), tilts and tilt axes, kept where both cameras see the whole board; the globals' information of
each is its Schur complement (planning.calibration_plan), so the greedy choice of :func:`recommend`
costs one small matrix inverse per candidate and step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValueRangeError
from ..geometry.poses import Pose, rotation_from_axis_angle
from ..geometry.rig import StereoRig
from ..imaging.synthetic import faces_both, visible_in_both
from .calibration_plan import PlannedViews, _information, _inverse, _json_number, _on_axis, _Setup
from .pinhole import BOARD

#: the candidate grid of :func:`recommend`: depths (m), tilts (deg) and tilt axes (deg in the image plane from x)
CANDIDATE_DEPTHS_M = (0.6, 0.8, 1.0, 1.3, 1.6, 2.0, 2.5, 3.0)
CANDIDATE_TILTS_DEG = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)
TILT_DIRECTIONS_DEG = (0.0, 90.0, 180.0, 270.0)


@dataclass(frozen=True)
class Recommendation:
    """What :func:`recommend` chose: per added view its depth (m), tilt (deg) and the direction of the
    tilt axis (deg in the image plane from the image's x: 0 tilts the board's top towards or away from
    the cameras, 90 its sides; see :func:`candidate_poses`), the largest of the two ports' sigma(d)
    (mm) after adding it; ``start_sigma_d_mm`` before any (inf without planned underwater views),
    whether ``target_d_mm`` was reached, the depths where no candidate was visible in both cameras,
    and a one-line ``advice``."""

    target_d_mm: float
    depths_m: list
    tilts_deg: list
    tilt_directions_deg: list
    sigma_d_mm: list
    start_sigma_d_mm: float
    reached: bool
    unseen_depths_m: list
    advice: str

    def to_dict(self) -> dict:
        return {"target_d_mm": self.target_d_mm, "reached": self.reached, "advice": self.advice,
                "start_sigma_d_mm": _json_number(self.start_sigma_d_mm),
                "views": [{"depth_m": d, "tilt_deg": t, "tilt_direction_deg": a, "sigma_d_mm": s}
                          for d, t, a, s in zip(self.depths_m, self.tilts_deg, self.tilt_directions_deg,
                                                self.sigma_d_mm)],
                "unseen_depths_m": self.unseen_depths_m}



def candidate_poses(rig: StereoRig, board=BOARD, depths_m=CANDIDATE_DEPTHS_M, tilts_deg=CANDIDATE_TILTS_DEG
                    ) -> tuple[list[Pose], np.ndarray, list]:
    """The candidate board poses of :func:`recommend`: the board centred on the rig's axis at each depth
    (m along the left optical axis), its rows along the image's x, tilted by each tilt (deg) about an axis
    in the image plane at each of :data:`TILT_DIRECTIONS_DEG` from the image's x (one untilted pose per
    depth); only the poses whose whole board is visible in both cameras (10 px inside the images) with
    its printed side facing them are kept.
    Returns (poses, (N, 3) depth m, tilt deg, direction deg per pose, the depths with no pose kept)."""
    centres = _on_axis(rig, depths_m)
    cameras = np.array([np.zeros(3), rig.left_from_right(np.zeros(3))])
    middle = board.outline.mean(axis=0)
    poses, grid, unseen = [], [], []
    for depth, centre in zip(depths_m, centres):
        found = 0
        for tilt in tilts_deg:
            for direction in (TILT_DIRECTIONS_DEG if tilt > 0 else (0.0,)):
                a = np.radians(direction)
                R = rotation_from_axis_angle(np.radians(tilt) * np.array([np.cos(a), np.sin(a), 0.0]))
                pose = Pose(R, centre - R @ middle)
                if faces_both(pose, centre, cameras) and visible_in_both(rig, pose.apply(board.outline), 10.0):
                    poses.append(pose)
                    grid.append((float(depth), float(tilt), float(direction)))
                    found += 1
        if not found:
            unseen.append(float(depth))
    return poses, np.array(grid).reshape(-1, 3), unseen


def _sigma_d(setup: _Setup, info: np.ndarray, pixel_sigma: float) -> np.ndarray:
    """max(sigma(d_left), sigma(d_right)) (mm) of information matrices (..., P, P)."""
    names = setup.names()
    idx = [names.index(f"{side}.interface_distance_m") for side in ("left", "right")]
    with np.errstate(invalid="ignore"):
        C = _inverse(info)
    var = np.diagonal(C, axis1=-2, axis2=-1)[..., idx]
    return pixel_sigma * 1e3 * np.sqrt(np.where(var > 0, var, np.inf)).max(axis=-1)


def recommend(rig: StereoRig, board=BOARD, *, target_d_mm: float, air: PlannedViews | None = None,
              water: PlannedViews | None = None, pixel_sigma: float = 0.3, max_views: int = 40,
              estimate_water: bool = False, free_extrinsics: bool = False, depths_m=CANDIDATE_DEPTHS_M,
              tilts_deg=CANDIDATE_TILTS_DEG) -> Recommendation:
    """Underwater board poses that bring max(sigma(d_left), sigma(d_right)) down to ``target_d_mm``.

    Greedy: starting from the planned views (``air``, kept fixed, makes it the joint adjustment;
    ``water``: underwater views already planned), each step adds the candidate of
    :func:`candidate_poses` (each used once) that lowers the predicted sigma(d) most, until the target
    is reached or ``max_views`` were added. A negligible prior (1e-9 of all candidates' information)
    keeps the sigmas finite while too few views are chosen to determine every parameter (they are then
    huge, not infinite).
    """
    if not (np.isfinite(target_d_mm) and target_d_mm > 0):
        raise ValueRangeError(f"target sigma(d): expected positive millimetres, got {target_d_mm}")
    if isinstance(max_views, bool) or not isinstance(max_views, (int, np.integer)) or max_views < 1:
        raise ValueRangeError(f"max views: expected a whole number of at least 1, got {max_views!r}")
    if not (np.isfinite(pixel_sigma) and pixel_sigma > 0):
        raise ValueRangeError(f"pixel sigma: expected positive pixels, got {pixel_sigma}")
    depths, tilts = np.asarray(depths_m, dtype=float).ravel(), np.asarray(tilts_deg, dtype=float).ravel()
    if depths.size == 0 or not np.all(np.isfinite(depths) & (depths > 0)):
        raise ValueRangeError(f"candidate depths: expected one or more positive depths in metres, got {list(depths_m)}")
    if tilts.size == 0 or not np.all(np.isfinite(tilts) & (tilts >= 0) & (tilts < 75)):
        raise ValueRangeError(f"candidate tilts: expected one or more angles of 0 to 75 degrees, got {list(tilts_deg)}")
    setup = _Setup(rig, board, estimate_water, free_extrinsics, joint=air is not None)
    poses, grid, unseen = candidate_poses(rig, board, depths_m, tilts_deg)
    if not poses:
        raise ValueRangeError(f"candidate depths {list(depths_m)} m: the board is visible in both cameras at none of "
                              f"them; give depths where it fits in the common field of view")
    candidates = _information(setup, poses, [])
    base = _information(setup, water.poses(rig, board) if water else [], air.poses(setup.air_rig, board) if air else [])
    A = base.sum(axis=0)
    prior = 1e-9 * np.diag(np.diagonal(candidates.sum(axis=0)))
    start = float(_sigma_d(setup, A + prior, pixel_sigma)) if water else np.inf
    chosen, sigmas = [], []
    remaining = list(range(len(poses)))
    current = start
    while current > target_d_mm and len(chosen) < max_views and remaining:
        trial = _sigma_d(setup, A + prior + candidates[remaining], pixel_sigma)
        best = remaining.pop(int(np.argmin(trial)))
        A = A + candidates[best]
        chosen.append(best)
        current = float(_sigma_d(setup, A + prior, pixel_sigma))
        sigmas.append(current)
    reached = current <= target_d_mm
    return Recommendation(target_d_mm=float(target_d_mm), depths_m=grid[chosen, 0].tolist(),
                          tilts_deg=grid[chosen, 1].tolist(), tilt_directions_deg=grid[chosen, 2].tolist(),
                          sigma_d_mm=sigmas, start_sigma_d_mm=start, reached=reached, unseen_depths_m=unseen,
                          advice=_advice(reached, target_d_mm, current, len(chosen), air, unseen))


def _advice(reached: bool, target: float, sigma: float, added: int, air, unseen) -> str:
    if reached:
        return f"sigma(d) {sigma:.2f} mm <= {target:g} mm with {added} added underwater view(s)"
    hints = ["more in-air views"] if air else []
    if unseen:
        hints.append(f"a smaller board, so that it fits both images at {', '.join(f'{d:g}' for d in unseen)} m")
    hints.append("a larger maximum of views or a more precise detection (a lower pixel sigma)")
    return (f"target not reached: sigma(d) {sigma:.2f} mm > {target:g} mm after {added} added view(s); try "
            f"{'; '.join(hints)}")
