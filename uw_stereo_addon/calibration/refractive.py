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

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import CalibrationError
from ..geometry.camera import PinholeCamera
from ..geometry.dome import DomePort
from ..geometry.interface import FlatInterface
from ..geometry.ports import FlatPort
from ..geometry.poses import axis_angle_from_rotation, rotation_from_axis_angle
from ..geometry.refractive import RefractiveCamera, paraxial_magnification
from ..geometry.rig import StereoRig
from ..reconstruction.uncertainty import INTRINSICS
from .least_squares import covariance, levenberg_marquardt

#: Residual (px) given to a point that the current parameters cannot image at all.
UNIMAGEABLE_PX = 1000.0


@dataclass(frozen=True, kw_only=True)
class HousingFacts:
    """What the user knows of one housing: glass thickness (m) and index, the water index (the start
    value when it is estimated), and the start of what is estimated: for a flat port (the default)
    a first guess of the interface distance (m); for a dome (``dome_inner_radius_m`` given, m) the
    decentring, ``initial_centre_m`` (dome centre in the camera frame, m). For a shared interface
    the facts of the left camera's housing describe it (``initial_distance_m`` its distance)."""

    glass_thickness_m: float
    n_glass: float
    n_water: float
    n_air: float = 1.0
    initial_distance_m: float = 0.03
    dome_inner_radius_m: float | None = None
    initial_centre_m: tuple = (0.0, 0.0, 0.0)

    def start_port(self):
        """The port the adjustment starts from: a flat port perpendicular to the optical axis at
        ``initial_distance_m``, or the dome at ``initial_centre_m``."""
        indices = {"n_air": self.n_air, "n_glass": self.n_glass, "n_water": self.n_water}
        if self.dome_inner_radius_m is not None:
            return DomePort(centre_m=self.initial_centre_m, inner_radius_m=self.dome_inner_radius_m,
                            glass_thickness_m=self.glass_thickness_m, **indices)
        return FlatPort(normal=(0.0, 0.0, 1.0), interface_distance_m=self.initial_distance_m,
                        glass_thickness_m=self.glass_thickness_m, **indices)

    def start_interface(self) -> FlatInterface:
        """A shared flat interface perpendicular to the left optical axis at ``initial_distance_m``."""
        return FlatInterface(normal=(0.0, 0.0, 1.0), distance_m=self.initial_distance_m,
                             glass_thickness_m=self.glass_thickness_m, n_air=self.n_air, n_glass=self.n_glass,
                             n_water=self.n_water)


@dataclass(frozen=True)
class RefractiveCalibration:
    """The result: the rig (for a single camera, ``rig.left`` is it and ``rig.right`` the same camera
    again), RMS of the underwater views and per-view RMS (px; in-air views of a joint adjustment
    prefixed "in air: "), every estimated parameter with its standard deviation, the correlations of
    the globals, warnings, the solver's report and how the in-air views were modelled."""

    rig: StereoRig
    rms_px: float
    per_view_rms_px: dict
    parameters: dict            # name -> (value, sigma), SI units (m, rad) and degrees for tilt
    correlations: dict          # (name, name) -> correlation of the globals
    warnings: list = field(default_factory=list)
    iterations: int = 0
    cost: float = 0.0
    converged: bool = True
    air_housings: bool = False  # in-air views modelled through the housings (with air outside)
    cameras: int = 2

    def housing_lines(self, truth_rig: StereoRig | None = None) -> list[str]:
        """One line per housing (or the shared interface): what was estimated, with 1 sigma (mm,
        deg), and the truth where ``truth_rig`` is given."""
        rig = self.rig
        if rig.interface is not None:
            truth = truth_rig.interface if truth_rig is not None else None
            return [f"  shared interface: {rig.interface.estimate_text(self.parameters, 'interface', truth)}"]
        lines = []
        for side in ("left", "right")[:self.cameras]:
            port = getattr(rig, side).port
            truth = getattr(truth_rig, side).port if truth_rig is not None else None
            truth = truth if truth is not None and truth.kind == port.kind else None  # a truth of another type: not shown
            lines.append(f"  {side} {'port' if port.kind == 'flat' else 'dome'}: "
                         f"{port.estimate_text(self.parameters, side, truth)}")
        return lines

    def in_air_text(self) -> str:
        """How the in-air views entered, for reports."""
        return self.rig.metadata.get("in_air_views", "none")


def initial_poses(pinhole: PinholeCamera, views, ratio: float) -> list[np.ndarray]:
    """Board poses (6,) per view by solvePnP on the paraxial model of the first camera (its in-air
    ray tangents divided by ``ratio``, see geometry.refractive.paraxial_magnification)."""
    import cv2

    out = []
    for view in views:
        xy, ok = pinhole.undistort_normalized(pinhole.pixels_to_normalized(_observed(view, 0)))
        if not ok.all():
            raise CalibrationError(f"view {view.name}: detected points outside the lens model's field of view")
        good, rvec, tvec = cv2.solvePnP(view.object_points.astype(np.float64), (xy / ratio).astype(np.float64),
                                        np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE)
        if not good:
            raise CalibrationError(f"view {view.name}: no initial board pose (solvePnP failed)")
        out.append(np.concatenate([rvec.ravel(), tvec.ravel()]))
    return out


def _observed(view, k: int) -> np.ndarray:
    """Detected pixels of camera ``k`` (0 left, 1 right) in a stereo view, or of a mono view's camera."""
    return view.pixels if hasattr(view, "pixels") else (view.left, view.right)[k]


class _Problem:
    """Parameter vector <-> model, residuals and the Jacobian's block structure.

    Layout: the globals (named in ``self.names``: each housing's free parameters, or the shared
    interface's, [n_water], [extrinsics], [intrinsics]), then 6 pose parameters per view: the
    underwater views, then the in-air views (if any). ``right=None`` is a single camera (mono
    views). The port types enter only through their ``FREE`` / ``free_values`` / ``with_free``."""

    def __init__(self, left, right, R, T, views, facts, estimate_water, free_extrinsics,
                 air_views=(), free_intrinsics=False, air_housings=False, shared_interface=False):
        self.pinholes = [left] if right is None else [left, right]
        self.sides = ("left", "right")[:len(self.pinholes)]
        self.facts = facts
        self.views = list(views) + list(air_views)
        self.n_water_views = len(views)
        self.R0, self.T0 = R, T
        self.air_housings = air_housings
        if shared_interface:
            if right is None:
                raise CalibrationError("a shared interface needs two cameras")
            self.interface0 = facts[0].start_interface()
            self.ports0 = []
            self.names = [f"interface.{k}" for k in FlatInterface.FREE]
        else:
            self.interface0 = None
            self.ports0 = [f.start_port() for f in facts[:len(self.pinholes)]]
            self.names = [f"{side}.{k}" for side, port in zip(self.sides, self.ports0) for k in port.FREE]
        self.n_housing = len(self.names)
        if estimate_water:
            self.names.append("n_water")
        if free_extrinsics and right is not None:
            self.names += ["rig.rx", "rig.ry", "rig.rz", "rig.tx_m", "rig.ty_m", "rig.tz_m"]
        if free_intrinsics:
            self.names += [f"{side}.{k}" for side in self.sides for k in INTRINSICS]
        self.index = {name: i for i, name in enumerate(self.names)}
        self.n_global = len(self.names)
        self.counts = [len(v.ids) for v in self.views]
        self.rows_per_point = 2 * len(self.pinholes)
        self.row_weights = np.ones(self.rows_per_point * sum(self.counts))  # see image_weights

    def image_blocks(self) -> list[slice]:
        """Residual rows of each image: per view, the left image's then the right image's."""
        starts = np.cumsum([0] + [2 * n for n in self.counts for _ in self.pinholes])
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
        parts = [self.interface0] if self.interface0 is not None else self.ports0
        g = [float(v) for part in parts for v in part.free_values()]
        if "n_water" in self.index:
            g.append(self.facts[0].n_water)
        if "rig.rx" in self.index:
            g += list(axis_angle_from_rotation(self.R0)) + list(self.T0)
        if f"{self.sides[0]}.fx" in self.index:
            for cam in self.pinholes:
                k1, k2, p1, p2, k3 = cam.dist[:5]
                g += [cam.fx, cam.fy, cam.cx, cam.cy, k1, k2, p1, p2, k3]
        return g

    def _get(self, g, name, default):
        return g[self.index[name]] if name in self.index else default

    def cameras(self, p):
        """(underwater RefractiveCameras (one per camera), R, T) at ``p``."""
        g = p[: self.n_global]
        if "rig.rx" in self.index:
            k = self.index["rig.rx"]
            R, T = rotation_from_axis_angle(g[k:k + 3]), g[k + 3:k + 6]
        else:
            R, T = self.R0, self.T0
        n_water = self._get(g, "n_water", self.facts[0].n_water)
        if self.interface0 is not None:
            interface = replace(self.interface0.with_free(g[:3]), n_water=n_water)
            ports = [interface.port_for(), interface.port_for(R, T)]
        else:
            ends = np.cumsum([len(port.FREE) for port in self.ports0])
            ports = [replace(port.with_free(g[e - len(port.FREE):e]), n_water=n_water)
                     for port, e in zip(self.ports0, ends)]
        cams = []
        for side, pinhole, port in zip(self.sides, self.pinholes, ports):
            if f"{side}.fx" in self.index:
                k = self.index[f"{side}.fx"]
                fx, fy, cx, cy, k1, k2, p1, p2, k3 = g[k:k + 9]
                # skew and k4-k6 (a rational model) stay as calibrated in air
                pinhole = PinholeCamera(K=[[fx, pinhole.skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
                                        image_size=pinhole.image_size, dist=(k1, k2, p1, p2, k3, *pinhole.dist[5:]))
            cams.append(RefractiveCamera(pinhole=pinhole, port=port))
        return cams, R, T

    def air_cameras(self, cams):
        """The cameras of the in-air views: through their housings with air outside, or bare."""
        return [RefractiveCamera(pinhole=c.pinhole, port=replace(c.port, n_water=1.0) if self.air_housings else None)
                for c in cams]

    def poses(self, p) -> np.ndarray:
        return p[self.n_global:].reshape(-1, 6)

    def residuals(self, p, weighted: bool = True):
        """Detected minus projected pixels, per view left then right rows, times ``row_weights``
        unless ``weighted`` is False."""
        cams, R, T = self.cameras(p)
        X = [v.object_points @ rotation_from_axis_angle(q[:3]).T + q[3:] for v, q in zip(self.views, self.poses(p))]
        out = []
        for group, group_cams in ((slice(0, self.n_water_views), cams),
                                  (slice(self.n_water_views, None), self.air_cameras(cams))):
            views, points = self.views[group], X[group]
            if not views:
                continue
            pts = np.concatenate(points)
            res = []
            for k, cam in enumerate(group_cams):
                d = cam.project(pts if k == 0 else pts @ R.T + T).pixels - np.concatenate([_observed(v, k) for v in views])
                d[~np.isfinite(d)] = UNIMAGEABLE_PX
                res.append(d)
            # per view, left then right rows: the block structure the Jacobian relies on
            start = 0
            for v in views:
                n = len(v.ids)
                out += [r[start:start + n].ravel() for r in res]
                start += n
        out = np.concatenate(out)
        return out * self.row_weights if weighted else out

    def jacobian(self, p):
        """Dense Jacobian by central differences, exploiting the block structure: each global is
        perturbed alone; the k-th pose parameter of every view at once (their rows are disjoint)."""
        n_views = len(self.views)
        rows_of_view = np.repeat(np.arange(n_views), [self.rows_per_point * n for n in self.counts])
        J = np.zeros((self.rows_per_point * sum(self.counts), len(p)))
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


def calibrate_refractive(left: PinholeCamera, right: PinholeCamera | None, R, T, views, facts, *,
                         estimate_water: bool = False, free_extrinsics: bool = False, air_views=(),
                         air_housings: bool = False, shared_interface: bool = False, f_scale_px: float = 1.0,
                         max_iterations: int = 100) -> RefractiveCalibration:
    """Calibrate the housings (and the board poses) from underwater views of a target.

    :param left, right: in-air intrinsics (kept fixed without ``air_views``, the start of the joint
        adjustment with them). ``right=None`` calibrates ONE camera: ``views`` and ``air_views`` are
        then mono views (``pixels``), and ``facts`` holds one :class:`HousingFacts`.
    :param R, T: in-air stereo extrinsics X_right = R X_left + T (T in m), kept unless ``free_extrinsics``
        (ignored for one camera).
    :param views: underwater stereo views (calibration.observations.StereoView: name, ids,
        object_points (N, 3) m in the target frame, left (N, 2) and right (N, 2) px), or mono views.
    :param facts: the housings' :class:`HousingFacts` (left, right): flat ports, or domes where
        ``dome_inner_radius_m`` is given; with ``shared_interface`` the left one describes the one
        flat interface both cameras look through (3 parameters for the rig instead of 3 per camera).
    :param air_views: in-air views of the same cameras. Given, the adjustment is JOINT: the
        intrinsics (fx, fy, cx, cy, k1, k2, p1, p2, k3) and the extrinsics are estimated from the in-air
        and the underwater images together (starting from ``left``, ``right``, ``R``, ``T``), so
        the housings' standard deviations include the intrinsics' uncertainty.
    :param air_housings: the in-air views were taken with the housings ON: they are modelled through
        the same ports with air outside (and so help to fix the housings); otherwise as bare cameras.
    """
    mono = right is None
    facts = tuple(facts)
    if len(facts) < (1 if mono or shared_interface else 2):
        raise CalibrationError(f"{len(facts)} housing description(s) for {'one camera' if mono else 'two cameras'}")
    if shared_interface and facts[0].dome_inner_radius_m is not None:
        raise CalibrationError("a shared interface is flat (a tank wall, a water surface): drop the dome radius")
    if len({f.n_water for f in facts}) > 1 and not estimate_water:
        raise CalibrationError(f"the housings give different water indices ({', '.join(str(f.n_water) for f in facts)}); "
                               f"both cameras are in the same water")
    three_d = any(np.ptp(v.object_points @ np.linalg.svd(v.object_points - v.object_points.mean(0))[2][2]) > 1e-6
                  for v in views)
    seen = "seen by the camera" if mono else "seen by both cameras"
    if len(views) < (1 if three_d else 3):
        raise CalibrationError(f"{len(views)} underwater view(s) with the board {seen}; a flat board "
                               f"needs at least 3 (better 10+, at several distances and angles) to separate the "
                               f"housing from the board distances; one view of a 3-D target can do")
    for v in list(views) + list(air_views):
        pixels = [_observed(v, k) for k in range(1 if mono else 2)]
        if not (all(np.all(np.isfinite(q)) for q in pixels) and np.all(np.isfinite(v.object_points))):
            raise CalibrationError(f"view {v.name}: NaN or infinite coordinates in the detections")
    R, T = np.asarray(R, dtype=float), np.asarray(T, dtype=float)
    joint = len(air_views) > 0
    problem = _Problem(left, right, R, T, views, facts, estimate_water, free_extrinsics or joint,
                       air_views=air_views, free_intrinsics=joint, air_housings=air_housings,
                       shared_interface=shared_interface)
    water_port = problem.cameras(np.asarray(problem.initial_globals()))[0][0].port
    air_ratio = paraxial_magnification(replace(water_port, n_water=1.0)) if air_housings else 1.0
    poses0 = initial_poses(left, views, paraxial_magnification(water_port)) + initial_poses(left, air_views, air_ratio)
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
    cams, R, T = problem.cameras(sol.x)
    res = problem.residuals(sol.x)  # weighted: the covariance is that of the weighted problem
    dist = np.linalg.norm(problem.residuals(sol.x, weighted=False).reshape(-1, 2), axis=1)
    weighted_dist = np.linalg.norm(res.reshape(-1, 2), axis=1)
    outlier_px = max(6 * np.median(weighted_dist), 0.5)
    inliers = weighted_dist < outlier_px  # the robust loss ignored the rest
    J = problem.jacobian(sol.x)
    keep = np.repeat(inliers, 2)
    view_of_row = np.repeat(np.arange(len(problem.views)), [problem.rows_per_point * n for n in problem.counts])[keep]
    J, r = J[keep], res[keep]
    cov = covariance(J, r, view_of_row, len(sol.x))
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    g = sol.x
    params = {name: (float(g[i]), float(sig[i])) for i, name in enumerate(problem.names)}
    # a flat port's or interface's tilt in degrees, and its normal, beside the tangents
    parts = ([("interface", problem.interface0.with_free(g[:3]))] if problem.interface0 is not None else
             [(side, c.port) for side, c in zip(problem.sides, cams)])
    for name, part in parts:
        if "tilt_a" in part.FREE:
            ia, ib = problem.index[f"{name}.tilt_a"], problem.index[f"{name}.tilt_b"]
            params[f"{name}.tilt_deg"] = (float(np.degrees(np.arctan(np.hypot(g[ia], g[ib])))),
                                          tilt_sigma_deg(g[ia], g[ib], cov[np.ix_([ia, ib], [ia, ib])]))
            # sigmas of the normal's tangents a, b (n = (a, b, 1) / |(a, b, 1)|)
            params[f"{name}.normal"] = (part.normal.tolist(), [float(sig[ia]), float(sig[ib]), 0.0])
    n = problem.n_global
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = np.nan_to_num(cov[:n, :n] / np.outer(sig[:n], sig[:n]))
    correlations = {(a, b): float(corr[i, j]) for i, a in enumerate(problem.names)
                    for j, b in enumerate(problem.names) if i < j}
    per_view, start, water_rows = {}, 0, np.zeros(len(dist), dtype=bool)
    points_per_row = len(problem.pinholes)
    for k, (view, count) in enumerate(zip(problem.views, problem.counts)):
        block = slice(start, start + points_per_row * count)
        name = view.name if k < problem.n_water_views else f"in air: {view.name}"
        per_view[name] = float(np.sqrt(np.mean(dist[block] ** 2)))
        water_rows[block] = k < problem.n_water_views
        start += points_per_row * count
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
        warnings.append(f"the boards span only {np.ptp(depths) * 100:.0f} cm in distance: the housing and "
                        f"the board distances can hardly be told apart; add views nearer and farther")
    for name in problem.names[:problem.n_housing]:
        if name.endswith("_m") and params[name][1] > 0.002:
            warnings.append(f"{name} is poorly determined (sigma {params[name][1] * 1e3:.1f} mm): add boards closer "
                            f"than 1 m and tilted boards")
    # the globals' covariance travels with the rig, so measurements can carry the calibration's
    # uncertainty (reconstruction/uncertainty.py)
    joint = problem.n_water_views < len(problem.views)
    if problem.air_housings and not joint:
        warnings.append("the in-air images were taken with the housings on, but the two-step method keeps the in-air "
                        "pinhole calibration, which absorbs the housings in air (a flat port: ~0.02-0.1 % of focal "
                        "length); the joint adjustment models them exactly")
    metadata = {"calibration": "refractive bundle adjustment",
                "in_air_views": ("through the housings" if problem.air_housings else "without housings") if joint
                else ("in-air pinhole kept (two-step), taken with the housings on" if problem.air_housings
                      else "in-air pinhole kept (two-step)"),
                "parameter_covariance": {"names": list(problem.names), "matrix": cov[:n, :n].tolist()}}
    interface = problem.interface0.with_free(g[:3]) if problem.interface0 is not None else None
    if interface is not None:
        interface = replace(interface, n_water=cams[0].port.n_water)
    rig = StereoRig(left=cams[0], right=cams[-1], R=R if len(cams) == 2 else np.eye(3),
                    T=T if len(cams) == 2 else np.zeros(3), metadata=metadata, interface=interface)
    return RefractiveCalibration(rig=rig, rms_px=float(np.sqrt(np.mean(dist[inliers & water_rows] ** 2))),
                                 per_view_rms_px=per_view, parameters=params, correlations=correlations,
                                 warnings=warnings, iterations=sol.iterations, cost=sol.cost,
                                 converged=sol.converged, air_housings=problem.air_housings,
                                 cameras=len(problem.pinholes))


def tilt_sigma_deg(a: float, b: float, C: np.ndarray) -> float:
    """Sigma (deg) of the tilt atan(r), r = |(a, b)|, of the normal (a, b, 1) / |(a, b, 1)|: first
    order from the tangents' covariance ``C`` (2, 2), or their combined sigma where the tilt is too
    small for a direction to exist."""
    r = np.hypot(a, b)
    spread = np.sqrt(max(np.trace(C), 0.0))
    if r > 3 * spread:
        grad = np.array([a, b]) / (r * (1 + r * r))
        return float(np.degrees(np.sqrt(max(grad @ C @ grad, 0.0))))
    return float(np.degrees(spread))
