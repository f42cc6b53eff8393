"""Underwater refractive calibration: housings, board poses (and optionally the stereo extrinsics and
the water index) by bundle adjustment of the EXACT reprojection error. By default the adjustment is
joint: the in-air views are adjusted with the underwater ones, so the intrinsics and extrinsics move
with the housings and their uncertainty reaches the housings' sigmas (``air_views``). Without in-air
views it is the two-step method of the exact-model binocular paper (docs/references.md [1]): in-air
intrinsics (Zhang 2000) kept fixed, then the housings underwater.

Parameters (all in the left camera / rig frame, metres):

- per housing: the port normal n = (a, b, 1) / |(a, b, 1)| (a, b = tangents of the tilt about y and
  x) and the interface distance d; glass thickness and index are the user's facts (fixed);
- optionally the water index (shared by both housings: the same water);
- optionally the stereo extrinsics (rotation vector, T); by default the in-air ones are kept, which is
  right when the cameras do not move in their housings (DESIGN.md: freeing them makes sigma(d) ~2.5x
  larger);
- per view: the board pose left_from_target (rotation vector, t).

Residuals: detected minus projected pixels of every board point in both images, with a robust loss
(soft L1, scale ``f_scale_px``) so a wrong detected corner does not spoil the result. The Jacobian
is block-sparse (each view's residuals depend on the globals and its own 6 pose parameters), which
the central-difference Jacobian exploits (2 x (globals + 6) evaluations whatever the number of
views); a robust Levenberg-Marquardt on the small normal equations does the rest (the problem is
ill-conditioned, d trades against the board distances: exact steps matter, iterative sparse solvers
stall here). Detection accuracy varies from image to image (foreshortened boards, blur), so after a
first solution every image is weighted by its own robustly estimated noise level and the problem
is solved again (twice). Standard deviations: per parameter the larger of the classical estimate
((J^T J)^-1 of the weighted problem times its residual variance) and the cluster-robust one with the
views as clusters, which stays honest when detection errors are correlated within an image.

Single-image mode (the Tsai 1987-style step of [1]): one stereo view of a 3-D target (two-plane) is
enough, since its depth range separates the port distance from the board distance.

Initialisation needs no guesses: each board pose comes from solvePnP on the left image with the
paraxial underwater model (in-air ray tangents divided by n_water), the ports start perpendicular to
the optical axis at ``initial_distance_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import CalibrationError
from ..geometry.camera import PinholeCamera
from ..geometry.ports import FlatPort
from ..geometry.poses import axis_angle_from_rotation, rotation_from_axis_angle
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig
from ..reconstruction.uncertainty import INTRINSICS, PORT_PARAMETERS
from .least_squares import covariance, levenberg_marquardt

#: Residual (px) given to a point that the current parameters cannot image at all.
UNIMAGEABLE_PX = 1000.0


@dataclass(frozen=True, kw_only=True)
class HousingFacts:
    """What the user knows of one housing: glass thickness (m) and index, the water index (the start
    value when it is estimated), and a first guess of the interface distance (m)."""

    glass_thickness_m: float
    n_glass: float
    n_water: float
    n_air: float = 1.0
    initial_distance_m: float = 0.03


@dataclass(frozen=True)
class RefractiveCalibration:
    """The result: the rig, RMS of the underwater views and per-view RMS (px; in-air views of a joint
    adjustment prefixed "in air: "), every estimated parameter with its standard deviation, the
    correlations of the globals, warnings, and the solver's report."""

    rig: StereoRig
    rms_px: float
    per_view_rms_px: dict
    parameters: dict            # name -> (value, sigma), SI units (m, rad) and degrees for tilt
    correlations: dict          # (name, name) -> correlation of the globals
    warnings: list = field(default_factory=list)
    iterations: int = 0
    cost: float = 0.0
    converged: bool = True


def _normal(a: float, b: float) -> np.ndarray:
    n = np.array([a, b, 1.0])
    return n / np.linalg.norm(n)


def _initial_poses(pinhole: PinholeCamera, views, n_water: float) -> list[np.ndarray]:
    """Board poses (6,) per view by solvePnP on the paraxial underwater model of the left camera."""
    import cv2

    out = []
    for view in views:
        xy, ok = pinhole.undistort_normalized(pinhole.pixels_to_normalized(view.left))
        if not ok.all():
            raise CalibrationError(f"view {view.name}: detected points outside the lens model's field of view")
        good, rvec, tvec = cv2.solvePnP(view.object_points.astype(np.float64), (xy / n_water).astype(np.float64),
                                        np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE)
        if not good:
            raise CalibrationError(f"view {view.name}: no initial board pose (solvePnP failed)")
        out.append(np.concatenate([rvec.ravel(), tvec.ravel()]))
    return out


class _Problem:
    """Parameter vector <-> model, residuals and the Jacobian's block structure.

    Layout: the globals (named in ``self.names``: ports, [n_water], [extrinsics], [intrinsics]),
    then 6 pose parameters per view: the underwater views, then the in-air views (if any)."""

    def __init__(self, left, right, R, T, views, facts, estimate_water, free_extrinsics,
                 air_views=(), free_intrinsics=False):
        self.left, self.right, self.facts = left, right, facts
        self.views = list(views) + list(air_views)
        self.n_water_views = len(views)
        self.R0, self.T0 = R, T
        self.names = [f"{side}.{k}" for side in ("left", "right") for k in PORT_PARAMETERS]
        if estimate_water:
            self.names.append("n_water")
        if free_extrinsics:
            self.names += ["rig.rx", "rig.ry", "rig.rz", "rig.tx_m", "rig.ty_m", "rig.tz_m"]
        if free_intrinsics:
            self.names += [f"{side}.{k}" for side in ("left", "right") for k in INTRINSICS]
        self.index = {name: i for i, name in enumerate(self.names)}
        self.n_global = len(self.names)
        self.counts = [len(v.ids) for v in self.views]
        self.row_weights = np.ones(4 * sum(self.counts))  # see image_weights

    def image_blocks(self) -> list[slice]:
        """Residual rows of each image: per view, the left image's then the right image's."""
        starts = np.cumsum([0] + [2 * n for n in self.counts for _ in range(2)])
        return [slice(a, b) for a, b in zip(starts[:-1], starts[1:])]

    def image_weights(self, p) -> np.ndarray:
        """Row weights that give every image the same noise level: detection accuracy varies from
        image to image (a strongly foreshortened board, blur), and images whose points are detected
        worse must count less. Each image's noise sigma is estimated robustly from its residuals
        at ``p`` (median of the squared distances / 1.386, the median of chi-square with 2 degrees of
        freedom), floored at half the median over images so a perfect image does not dominate; the
        weight is median sigma / sigma, so the weighted residuals stay in pixels."""
        d2 = (self.residuals(p, weighted=False).reshape(-1, 2) ** 2).sum(axis=1)
        sigma = np.array([np.sqrt(np.median(d2[b.start // 2:b.stop // 2]) / 1.386) for b in self.image_blocks()])
        ref = float(np.median(sigma))
        weights = ref / np.maximum(sigma, 0.5 * ref)
        out = np.empty_like(self.row_weights)
        for b, w in zip(self.image_blocks(), weights):
            out[b] = w
        return out

    def initial_globals(self) -> list:

        g = [0.0, 0.0, self.facts[0].initial_distance_m, 0.0, 0.0, self.facts[1].initial_distance_m]
        if "n_water" in self.index:
            g.append(self.facts[0].n_water)
        if "rig.rx" in self.index:
            g += list(axis_angle_from_rotation(self.R0)) + list(self.T0)
        if "left.fx" in self.index:
            for cam in (self.left, self.right):
                k1, k2, p1, p2, k3 = cam.dist[:5]
                g += [cam.fx, cam.fy, cam.cx, cam.cy, k1, k2, p1, p2, k3]
        return g

    def _get(self, g, name, default):
        return g[self.index[name]] if name in self.index else default

    def cameras(self, p):
        """(left, right) RefractiveCameras underwater, their pinholes, and R, T, at ``p``."""
        g = p[: self.n_global]
        if "rig.rx" in self.index:
            k = self.index["rig.rx"]
            R, T = rotation_from_axis_angle(g[k:k + 3]), g[k + 3:k + 6]
        else:
            R, T = self.R0, self.T0
        cams = []
        for i, (side, pinhole, facts) in enumerate((("left", self.left, self.facts[0]),
                                                    ("right", self.right, self.facts[1]))):
            if f"{side}.fx" in self.index:
                k = self.index[f"{side}.fx"]
                fx, fy, cx, cy, k1, k2, p1, p2, k3 = g[k:k + 9]
                # skew and k4-k6 (a rational model) stay as calibrated in air
                pinhole = PinholeCamera(K=[[fx, pinhole.skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
                                        image_size=pinhole.image_size, dist=(k1, k2, p1, p2, k3, *pinhole.dist[5:]))
            port = FlatPort(normal=_normal(g[3 * i], g[3 * i + 1]), interface_distance_m=max(g[3 * i + 2], 0.0),
                            glass_thickness_m=facts.glass_thickness_m, n_air=facts.n_air, n_glass=facts.n_glass,
                            n_water=self._get(g, "n_water", facts.n_water))
            cams.append(RefractiveCamera(pinhole=pinhole, port=port))
        return cams[0], cams[1], R, T

    def poses(self, p) -> np.ndarray:
        return p[self.n_global:].reshape(-1, 6)

    def residuals(self, p, weighted: bool = True):
        """Detected minus projected pixels, per view left then right rows, times ``row_weights``
        unless ``weighted`` is False."""
        left, right, R, T = self.cameras(p)
        in_air = (RefractiveCamera(pinhole=left.pinhole), RefractiveCamera(pinhole=right.pinhole))
        X = [v.object_points @ rotation_from_axis_angle(q[:3]).T + q[3:] for v, q in zip(self.views, self.poses(p))]
        out = []
        for group, (cam_l, cam_r) in ((slice(0, self.n_water_views), (left, right)),
                                      (slice(self.n_water_views, None), in_air)):
            views, points = self.views[group], X[group]
            if not views:
                continue
            pts = np.concatenate(points)
            res = []
            for cam, P, obs in ((cam_l, pts, [v.left for v in views]), (cam_r, pts @ R.T + T, [v.right for v in views])):
                d = cam.project(P).pixels - np.concatenate(obs)
                d[~np.isfinite(d)] = UNIMAGEABLE_PX
                res.append(d)
            # per view, left then right rows: the block structure the Jacobian relies on
            start = 0
            for v in views:
                n = len(v.ids)
                out += [res[0][start:start + n].ravel(), res[1][start:start + n].ravel()]
                start += n
        out = np.concatenate(out)
        return out * self.row_weights if weighted else out

    def jacobian(self, p):
        """Dense Jacobian by central differences, exploiting the block structure: each global is
        perturbed alone; the k-th pose parameter of every view at once (their rows are disjoint)."""
        n_views = len(self.views)
        rows_of_view = np.repeat(np.arange(n_views), [4 * n for n in self.counts])
        J = np.zeros((4 * sum(self.counts), len(p)))
        steps = 1e-6 * (1.0 + np.abs(p))
        for j in range(self.n_global):
            e = np.zeros_like(p)
            e[j] = steps[j]
            J[:, j] = (self.residuals(p + e) - self.residuals(p - e)) / (2 * steps[j])
        for k in range(6):
            cols = self.n_global + 6 * np.arange(n_views) + k
            e = np.zeros_like(p)
            e[cols] = steps[cols]
            diff = (self.residuals(p + e) - self.residuals(p - e)) / (2 * steps[cols][rows_of_view])
            J[np.arange(len(diff)), cols[rows_of_view]] = diff
        return J


def calibrate_refractive(left: PinholeCamera, right: PinholeCamera, R, T, views,
                         facts: tuple[HousingFacts, HousingFacts], *, estimate_water: bool = False,
                         free_extrinsics: bool = False, air_views=(), f_scale_px: float = 1.0,
                         max_iterations: int = 100) -> RefractiveCalibration:
    """Calibrate both housings (and the board poses) from underwater stereo views of a target.

    :param left, right: in-air intrinsics (kept fixed without ``air_views``, the start of the joint
        adjustment with them).
    :param R, T: in-air stereo extrinsics X_right = R X_left + T (T in m), kept unless ``free_extrinsics``.
    :param views: underwater stereo views (calibration.observations.StereoView: name, ids,
        object_points (N, 3) m in the target frame, left (N, 2) and right (N, 2) px).
    :param facts: the two housings' :class:`HousingFacts` (left, right).
    :param air_views: in-air stereo views of the same cameras. Given, the adjustment is JOINT: the
        intrinsics (fx, fy, cx, cy, k1, k2, p1, p2, k3) and the extrinsics are estimated from the in-air
        and the underwater images together (starting from ``left``, ``right``, ``R``, ``T``), so
        the housings' standard deviations include the intrinsics' uncertainty.
    """
    three_d = any(np.ptp(v.object_points @ np.linalg.svd(v.object_points - v.object_points.mean(0))[2][2]) > 1e-6
                  for v in views)
    if len(views) < (1 if three_d else 3):
        raise CalibrationError(f"{len(views)} underwater view(s) with the board seen by both cameras; a flat board "
                               f"needs at least 3 (better 10+, at several distances and angles) to separate the "
                               f"port distance from the board distances; one view of a 3-D target can do")
    for v in list(views) + list(air_views):
        if not (np.all(np.isfinite(v.left)) and np.all(np.isfinite(v.right)) and np.all(np.isfinite(v.object_points))):
            raise CalibrationError(f"view {v.name}: NaN or infinite coordinates in the detections")
    R, T = np.asarray(R, dtype=float), np.asarray(T, dtype=float)
    joint = len(air_views) > 0
    problem = _Problem(left, right, R, T, views, facts, estimate_water, free_extrinsics or joint,
                       air_views=air_views, free_intrinsics=joint)
    poses0 = _initial_poses(left, views, facts[0].n_water) + _initial_poses(left, air_views, 1.0)
    p0 = np.concatenate([problem.initial_globals(), np.concatenate(poses0)])
    sol = levenberg_marquardt(problem.residuals, problem.jacobian, p0, f_scale=f_scale_px,
                              max_iterations=max_iterations)
    for _ in range(2):  # re-solve with every image weighted by its own noise level
        if not sol.converged:
            break
        problem.row_weights = problem.image_weights(sol.x)
        sol = levenberg_marquardt(problem.residuals, problem.jacobian, sol.x, f_scale=f_scale_px,
                                  max_iterations=max_iterations)
    if not sol.converged:
        raise CalibrationError(f"the bundle adjustment did not converge in {sol.iterations} iterations; nothing was "
                               f"saved. Check the housing facts (glass thickness, indices) and that the boards were "
                               f"detected right")
    return _result(problem, sol)


def _result(problem: _Problem, sol) -> RefractiveCalibration:
    left, right, R, T = problem.cameras(sol.x)
    res = problem.residuals(sol.x)  # weighted: the covariance is that of the weighted problem
    dist = np.linalg.norm(problem.residuals(sol.x, weighted=False).reshape(-1, 2), axis=1)
    weighted_dist = np.linalg.norm(res.reshape(-1, 2), axis=1)
    outlier_px = max(6 * np.median(weighted_dist), 0.5)
    inliers = weighted_dist < outlier_px  # the robust loss ignored the rest
    J = problem.jacobian(sol.x)
    keep = np.repeat(inliers, 2)
    view_of_row = np.repeat(np.arange(len(problem.views)), [4 * n for n in problem.counts])[keep]
    J, r = J[keep], res[keep]
    cov = covariance(J, r, view_of_row, len(sol.x))
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    params, g = {}, sol.x
    for i, side in enumerate(("left", "right")):
        a, b, d = g[3 * i: 3 * i + 3]
        port = (left if side == "left" else right).port
        params[f"{side}.interface_distance_m"] = (float(d), float(sig[3 * i + 2]))
        # tilt = atan(r), r = |(a, b)|; first-order sigma from the tangents' covariance, or their
        # combined sigma where the tilt is too small for a direction to exist
        r = np.hypot(a, b)
        C = cov[3 * i:3 * i + 2, 3 * i:3 * i + 2]
        spread = np.sqrt(max(np.trace(C), 0.0))
        if r > 3 * spread:
            grad = np.array([a, b]) / (r * (1 + r * r))
            dtilt = np.degrees(np.sqrt(max(grad @ C @ grad, 0.0)))
        else:
            dtilt = np.degrees(spread)
        tilt = np.degrees(np.arctan(r))
        params[f"{side}.tilt_deg"] = (float(tilt), float(dtilt))
        # sigmas of the normal's tangents a, b (n = (a, b, 1) / |(a, b, 1)|)
        params[f"{side}.normal"] = (port.normal.tolist(), [float(sig[3 * i]), float(sig[3 * i + 1]), 0.0])
    for name in problem.names[6:]:  # n_water, extrinsics, intrinsics where estimated
        params[name] = (float(g[problem.index[name]]), float(sig[problem.index[name]]))
    n = problem.n_global
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = np.nan_to_num(cov[:n, :n] / np.outer(sig[:n], sig[:n]))
    correlations = {(a, b): float(corr[i, j]) for i, a in enumerate(problem.names)
                    for j, b in enumerate(problem.names) if i < j}
    per_view, start, water_rows = {}, 0, np.zeros(len(dist), dtype=bool)
    for k, (view, count) in enumerate(zip(problem.views, problem.counts)):
        block = slice(start, start + 2 * count)
        name = view.name if k < problem.n_water_views else f"in air: {view.name}"
        per_view[name] = float(np.sqrt(np.mean(dist[block] ** 2)))
        water_rows[block] = k < problem.n_water_views
        start += 2 * count
    warnings = []
    undetermined = [name for name, s_ in zip(problem.names, sig) if s_ == 0.0]
    if undetermined:
        warnings.append(f"the data do not determine {', '.join(undetermined)} (reported sigma 0); add views")
    if (~inliers).any():
        warnings.append(f"{int((~inliers).sum())} detected point(s) were treated as outliers (more than "
                        f"{outlier_px:.2f} px off)")
    depths = np.array([np.median((v.object_points @ rotation_from_axis_angle(q[:3]).T + q[3:])[:, 2]) for v, q in
                       zip(problem.views[:problem.n_water_views], problem.poses(sol.x))])
    if np.ptp(depths) < 0.3:
        warnings.append(f"the boards span only {np.ptp(depths) * 100:.0f} cm in distance: the port distance and "
                        f"the board distances can hardly be told apart; add views nearer and farther")
    for side in ("left", "right"):
        if params[f"{side}.interface_distance_m"][1] > 0.002:
            warnings.append(f"{side} port distance is poorly determined (sigma "
                            f"{params[f'{side}.interface_distance_m'][1] * 1e3:.1f} mm): add boards closer than 1 m "
                            f"and tilted boards")
    # the globals' covariance travels with the rig, so measurements can carry the calibration's
    # uncertainty (reconstruction/uncertainty.py)
    metadata = {"calibration": "refractive bundle adjustment",
                "parameter_covariance": {"names": list(problem.names), "matrix": cov[:n, :n].tolist()}}
    rig = StereoRig(left=left, right=right, R=R, T=T, metadata=metadata)
    return RefractiveCalibration(rig=rig, rms_px=float(np.sqrt(np.mean(dist[inliers & water_rows] ** 2))),
                                 per_view_rms_px=per_view, parameters=params, correlations=correlations,
                                 warnings=warnings, iterations=sol.iterations, cost=sol.cost,
                                 converged=sol.converged)
