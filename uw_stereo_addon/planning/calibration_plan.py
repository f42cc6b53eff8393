"""Planning a calibration before the dive: how well will the planned board views pin down the housings?

A planned view set (:class:`PlannedViews`: how many boards, at which distances, tilted how far) is
simulated on the rig (imaging.synthetic.sample_poses, the board's points projected exactly by
planning.pinhole.simulated_views). The calibration it feeds is the one calibration.refractive runs
(the same parameters, names and options): in-air views make it the joint adjustment (intrinsics and
extrinsics free), without them the two-step one (in-air intrinsics taken as exact, as its reported
sigmas do). The Jacobian J of that adjustment's residuals is evaluated at the TRUE parameters (the
rig's housings, intrinsics and extrinsics, and the simulated board poses), where the residuals are
zero, and the predicted covariance of the global parameters is the classical one,

    C = pixel_sigma^2 (J^T J)^-1,

for independent Gaussian detection noise of ``pixel_sigma`` px in every image coordinate. Each view's
residuals depend on the globals and on its own 6 pose parameters only, so the globals' information
is a sum over views of Schur complements, I_v = Jg^T Jg - Jg^T Jp (Jp^T Jp)^-1 Jp^T Jg (Jg, Jp: the
view's Jacobian columns of the globals and of its pose), and C = pixel_sigma^2 (sum_v I_v)^-1. That
makes adding a view cheap, which planning.board_recommendation uses to choose board poses greedily.

Units: the covariance in SI (m, rad, px for the intrinsics), as calibration.refractive stores it in
the rig's metadata; the reported sigmas give the port distance d in mm and its tilt in degrees.
Distances of boards and bars are depths along the left camera's optical axis (z of the rig frame),
as sample_poses draws them.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from ..calibration.refractive import HousingFacts, _Problem, tilt_sigma_deg
from ..errors import CalibrationError, ValueRangeError
from ..geometry.poses import Pose, axis_angle_from_rotation
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig
from ..imaging.synthetic import sample_poses
from ..reconstruction.triangulation import triangulate_midpoint
from ..reconstruction.uncertainty import PORT_PARAMETERS, calibration_sigma
from .pinhole import BOARD, simulated_views

#: depths (m) of the bar whose calibration-share length sigma a plan reports
DEFAULT_RANGES_M = (1.0, 2.0, 3.0)
#: the bar's orientations in the plane across the rig's axis, degrees from the baseline direction
BAR_ORIENTATIONS_DEG = (0.0, 45.0, 90.0, 135.0)
#: views per Jacobian evaluation (bounds the memory of the dense per-chunk Jacobian)
CHUNK_VIEWS = 16
#: largest residual (px) at the true parameters: more means the model was not rebuilt exactly
EXACT_PX = 1e-6


@dataclass(frozen=True)
class PlannedViews:
    """A planned set of board views: ``count`` poses with the board's centre at depths drawn uniformly
    from ``depth_range_m`` (near, far) m along the left optical axis, tilted up to ``max_tilt_deg``,
    spread over the image (imaging.synthetic.sample_poses with ``seed``)."""

    count: int
    depth_range_m: tuple[float, float]
    max_tilt_deg: float = 40.0
    seed: int = 0

    def __post_init__(self):
        if isinstance(self.count, bool) or not isinstance(self.count, (int, np.integer)) or self.count < 1:
            raise ValueRangeError(f"views count: expected a whole number of at least 1, got {self.count!r}")
        near, far = (float(v) for v in self.depth_range_m)
        if not (np.isfinite(near) and np.isfinite(far) and 0 < near <= far):
            raise ValueRangeError(f"views depth range: expected 0 < near <= far metres, got {near}, {far}")
        if not (np.isfinite(self.max_tilt_deg) and 0 <= self.max_tilt_deg < 75):
            raise ValueRangeError(f"views max tilt: expected 0 to 75 degrees (a board tilted further does not face "
                                  f"the cameras), got {self.max_tilt_deg}")
        object.__setattr__(self, "depth_range_m", (near, far))

    def poses(self, rig: StereoRig, board) -> list[Pose]:
        """The simulated board poses (left_from_target) on ``rig``."""
        return sample_poses(rig, board.outline, self.count, depth_range_m=self.depth_range_m,
                            max_tilt_deg=self.max_tilt_deg, seed=self.seed)

    def describe(self) -> str:
        near, far = self.depth_range_m
        return f"{self.count} at {near:g}-{far:g} m, tilt <= {self.max_tilt_deg:g} deg"


@dataclass(frozen=True)
class CalibrationPlan:
    """A predicted calibration.

    - ``names``: its global parameters (calibration.refractive's names and order), ``covariance``
      (P, P) of them in SI units;
    - ``values`` and ``sigmas``: per reported parameter, the planned (true) value and its predicted
      1-sigma: ``left.interface_distance_mm`` (mm), ``left.tilt_deg`` (deg, derived from the normal's
      tangents as calibration.refractive reports it), the same for ``right``, then every other
      global (``n_water``, ``rig.rx`` .. ``rig.tz_m``, ``left.fx`` .. ``right.k3``) in SI;
    - ``rig``: the planned rig carrying ``covariance`` in ``metadata["parameter_covariance"]``, so
      reconstruction.uncertainty and the measurement code use it as a real calibration's;
    - ``length_sigma_mm``: depth (m) -> the calibration's share of the 1-sigma of a ``length_m`` bar
      (mm, see :func:`bar_sigma_mm`), NaN where the bar does not fit in both images.
    """

    names: list
    covariance: np.ndarray
    values: dict
    sigmas: dict
    rig: StereoRig
    length_m: float
    length_sigma_mm: dict
    pixel_sigma: float
    method: str            # "joint" (with in-air views) or "two-step"
    water: PlannedViews
    air: PlannedViews | None = None

    def to_dict(self) -> dict:
        return {"method": self.method, "pixel_sigma_px": self.pixel_sigma,
                "water_views": _views_dict(self.water), "air_views": _views_dict(self.air),
                "parameters": {k: {"value": self.values[k], "sigma": self.sigmas[k], "unit": unit(k)}
                               for k in self.sigmas},
                "length_m": self.length_m,
                "length_sigma_mm": {f"{r:g}": _json_number(s) for r, s in self.length_sigma_mm.items()},
                "parameter_covariance": {"names": list(self.names), "matrix": self.covariance.tolist()}}


def unit(name: str) -> str:
    """The unit of a reported parameter (see :class:`CalibrationPlan`)."""
    if name.endswith("_mm"):
        return "mm"
    if name.endswith("_deg"):
        return "deg"
    if name.endswith("_m"):
        return "m"
    if name.startswith("rig.r"):
        return "rad"
    if name.split(".")[-1] in ("fx", "fy", "cx", "cy"):
        return "px"
    return ""


def _views_dict(views: PlannedViews | None) -> dict | None:
    if views is None:
        return None
    return {"count": int(views.count), "depth_range_m": list(views.depth_range_m), "max_tilt_deg": views.max_tilt_deg,
            "seed": views.seed}


def _json_number(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


# ---------------------------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class _Setup:
    """The calibration being planned: the true rig, the board, and calibrate_refractive's options."""

    rig: StereoRig
    board: object
    estimate_water: bool
    free_extrinsics: bool
    joint: bool
    facts: tuple = field(init=False)

    def __post_init__(self):
        for side in ("left", "right"):
            port = getattr(self.rig, side).port
            if port is None:
                raise CalibrationError(f"{side} camera: no flat port, nothing to calibrate underwater (plan a "
                                       f"rig with housings)")
            if port.kind != "flat" or self.rig.interface is not None:
                raise CalibrationError(f"{side} camera: the calibration planner plans rigs with a flat port on each "
                                       f"camera; this rig has {'a shared interface' if self.rig.interface else 'a ' + port.kind + ' port'}")
        object.__setattr__(self, "facts", tuple(
            HousingFacts(glass_thickness_m=c.port.glass_thickness_m, n_glass=c.port.n_glass, n_water=c.port.n_water,
                         n_air=c.port.n_air, initial_distance_m=c.port.interface_distance_m)
            for c in (self.rig.left, self.rig.right)))

    @property
    def air_rig(self) -> StereoRig:
        """The same cameras out of their housings."""
        return StereoRig(left=RefractiveCamera(pinhole=self.rig.left.pinhole),
                         right=RefractiveCamera(pinhole=self.rig.right.pinhole), R=self.rig.R, T=self.rig.T)

    def problem(self, water_views, air_views) -> _Problem:
        """calibrate_refractive's problem on these views (the joint one frees extrinsics and intrinsics)."""
        return _Problem(self.rig.left.pinhole, self.rig.right.pinhole, self.rig.R, self.rig.T, water_views,
                        self.facts, self.estimate_water, self.free_extrinsics or self.joint, air_views=air_views,
                        free_intrinsics=self.joint)

    def names(self) -> list:
        return self.problem([], []).names

    def true_parameters(self, problem: _Problem, poses) -> np.ndarray:
        """The parameter vector of ``problem`` at the truth: the globals (the housings' tangents and
        distances; water index, extrinsics and intrinsics are the problem's start values, which are the
        rig's own) then 6 pose parameters (rotation vector, t m) per view, in ``problem.views``' order."""
        g = np.array(problem.initial_globals(), dtype=float)
        for side in ("left", "right"):
            n = getattr(self.rig, side).port.normal
            g[problem.index[f"{side}.tilt_a"]] = n[0] / n[2]
            g[problem.index[f"{side}.tilt_b"]] = n[1] / n[2]
        q = [np.concatenate([axis_angle_from_rotation(pose.R), pose.t]) for pose in poses]
        return np.concatenate([g, *q])


def _schur_information(problem: _Problem, J: np.ndarray) -> np.ndarray:
    """(V, P, P) information of the globals from each view (unit pixel noise), the view's pose eliminated."""
    ng = problem.n_global
    starts = np.cumsum([0] + [4 * n for n in problem.counts])
    out = np.empty((len(problem.views), ng, ng))
    for k, (a, b) in enumerate(itertools.pairwise(starts)):
        Jg, Jp = J[a:b, :ng], J[a:b, ng + 6 * k:ng + 6 * k + 6]
        cross = Jg.T @ Jp
        out[k] = Jg.T @ Jg - cross @ np.linalg.solve(Jp.T @ Jp, cross.T)
    return out


def _information(setup: _Setup, water_poses, air_poses) -> np.ndarray:
    """(V, P, P) per-view information of the globals: the underwater views' then the in-air views'."""
    sets = [(p, True) for p in water_poses] + [(p, False) for p in air_poses]
    out = []
    for start in range(0, len(sets), CHUNK_VIEWS):
        chunk = sets[start:start + CHUNK_VIEWS]
        water = [pose for pose, wet in chunk if wet]
        air = [pose for pose, wet in chunk if not wet]
        problem = setup.problem(simulated_views(setup.rig, water, setup.board, "underwater"),
                                simulated_views(setup.air_rig, air, setup.board, "in air"))
        p = setup.true_parameters(problem, water + air)
        worst = float(np.max(np.abs(problem.residuals(p))))
        if worst > EXACT_PX:
            raise CalibrationError(f"the planned rig is not reproduced by the calibration's model ({worst:.2g} px off "
                                   f"at the true parameters): its cameras use a model the calibration cannot hold")
        out.append(_schur_information(problem, problem.jacobian(p)))
    return np.concatenate(out) if out else np.zeros((0, len(setup.names()), len(setup.names())))


def _inverse(A: np.ndarray) -> np.ndarray:
    """Inverse of the (..., P, P) information, equilibrated by its diagonal (the globals' units differ by
    orders of magnitude: metres, radians, pixels)."""
    s = 1.0 / np.sqrt(np.maximum(np.diagonal(A, axis1=-2, axis2=-1), 1e-300))
    return np.linalg.inv(A * s[..., :, None] * s[..., None, :]) * s[..., :, None] * s[..., None, :]


# ---------------------------------------------------------------------------------------------- prediction


def _reported(setup: _Setup, names: list, cov: np.ndarray) -> tuple[dict, dict]:
    """(values, sigmas) per reported parameter (see :class:`CalibrationPlan`)."""
    problem = setup.problem([], [])
    g = setup.true_parameters(problem, [])
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    values, sigmas = {}, {}
    for side in ("left", "right"):
        ia, ib, idist = (problem.index[f"{side}.{k}"] for k in ("tilt_a", "tilt_b", "interface_distance_m"))
        values[f"{side}.interface_distance_mm"] = float(g[idist] * 1e3)
        sigmas[f"{side}.interface_distance_mm"] = float(sig[idist] * 1e3)
        values[f"{side}.tilt_deg"] = getattr(setup.rig, side).port.tilt_deg
        sigmas[f"{side}.tilt_deg"] = tilt_sigma_deg(g[ia], g[ib], cov[np.ix_([ia, ib], [ia, ib])])
    for name in names:
        if name.split(".")[-1] not in PORT_PARAMETERS:  # n_water, extrinsics, intrinsics where estimated
            values[name], sigmas[name] = float(g[problem.index[name]]), float(sig[problem.index[name]])
    return values, sigmas


def _rig_axis(rig: StereoRig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(origin, axis, across, down) in the rig frame: the middle of the two camera centres, the unit mean
    of the two optical axes, the baseline direction made perpendicular to it, and axis x across."""
    origin = rig.left_from_right(np.zeros(3)) / 2
    axis = np.array([0.0, 0.0, 1.0]) + rig.R.T @ np.array([0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    across = 2 * origin - axis * (2 * origin @ axis)
    across /= np.linalg.norm(across)
    return origin, axis, across, np.cross(axis, across)


def _on_axis(rig: StereoRig, depths_m) -> np.ndarray:
    """(N, 3) points of the rig's axis (see :func:`_rig_axis`) at depths ``depths_m`` (N,) m along the
    left optical axis."""
    origin, axis, _, _ = _rig_axis(rig)
    s = (np.asarray(depths_m, dtype=float) - origin[2]) / axis[2]
    return origin + s[:, None] * axis


def bar_ends(rig: StereoRig, length_m: float = 0.5, ranges_m=DEFAULT_RANGES_M) -> tuple[np.ndarray, np.ndarray]:
    """The bars of :func:`bar_sigma_mm`: their ends (D, K, 2, 3) m in the rig frame, per depth (D) and
    orientation (K, :data:`BAR_ORIENTATIONS_DEG`), and (D, K) True where both ends are inside both images.

    At each depth (m along the left optical axis) the bar is centred on the rig's axis (the line from
    the middle of the two camera centres along the mean of the optical axes) and lies across it, at
    :data:`BAR_ORIENTATIONS_DEG` from the baseline direction (along the baseline, the two diagonals,
    upright)."""
    if not (np.isfinite(length_m) and length_m > 0):
        raise ValueRangeError(f"bar length: expected a positive length in metres, got {length_m}")
    ranges = np.asarray(ranges_m, dtype=float).ravel()
    if ranges.size == 0 or not np.all(np.isfinite(ranges) & (ranges > 0)):
        raise ValueRangeError(f"bar ranges: expected positive depths in metres, got {list(ranges_m)}")
    _, _, across, down = _rig_axis(rig)
    angles = np.radians(BAR_ORIENTATIONS_DEG)
    u = np.cos(angles)[:, None] * across + np.sin(angles)[:, None] * down        # (K, 3)
    half = np.array([-0.5, 0.5])[:, None] * length_m                             # (2, 1)
    ends = _on_axis(rig, ranges)[:, None, None] + half[None, None] * u[None, :, None]
    X = ends.reshape(-1, 3)
    left, right = rig.left.project(X), rig.right.project(rig.right_from_left(X))
    return ends, (left.valid & right.valid).reshape(ends.shape[:3]).all(axis=2)  # valid: imaged inside the image


def bar_lengths(rig: StereoRig, pixels: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Lengths (...) m of bars whose ends' (left, right) pixels (..., 2, 2) ``rig`` triangulates (the
    midpoint of the exact rays)."""
    P = triangulate_midpoint(rig, *pixels)[0]
    return np.linalg.norm(P[..., 1, :] - P[..., 0, :], axis=-1)


def bar_sigma_mm(rig: StereoRig, length_m: float = 0.5, ranges_m=DEFAULT_RANGES_M) -> dict:
    """The calibration's share (reconstruction.uncertainty.calibration_sigma, from the covariance the rig
    carries) of the 1-sigma (mm) of a bar ``length_m`` long: depth (m) -> sigma.

    The bars of :func:`bar_ends`: their ends' exact pixels on ``rig`` are triangulated with the
    calibration's parameters moved; the sigma is the mean over the orientations whose both ends are
    inside both images, NaN where none is."""
    ends, fits = bar_ends(rig, length_m, ranges_m)
    pixels = (rig.left.project(ends).pixels, rig.right.project(rig.right_from_left(ends)).pixels)
    with np.errstate(invalid="ignore"):
        sigma = calibration_sigma(rig, lambda r: bar_lengths(r, pixels))
    if sigma is None:
        raise CalibrationError("the rig carries no calibration covariance (metadata.parameter_covariance)")
    with np.errstate(invalid="ignore"):
        mean = np.where(fits, sigma, 0.0).sum(axis=1) / fits.sum(axis=1)
    return {float(r): float(m * 1e3) for r, m in zip(np.ravel(ranges_m), mean)}


def predict_calibration(rig: StereoRig, board=BOARD, *, water: PlannedViews, air: PlannedViews | None = None,
                        pixel_sigma: float = 0.3, estimate_water: bool = False, free_extrinsics: bool = False,
                        length_m: float = 0.5, ranges_m=DEFAULT_RANGES_M) -> CalibrationPlan:
    """The predicted calibration of ``rig`` (its housings, intrinsics and extrinsics taken as the truth)
    from the planned board views (see the module docstring).

    :param rig: any StereoRig with flat ports on both cameras (planning.design.RigDesign.rig() or a
        calibrated one).
    :param board: the planar target (imaging.targets: Chessboard, ...; its ``points`` and ``outline``).
    :param water: the underwater views (at least 3: a flat board cannot separate d from its distance
        with fewer).
    :param air: in-air views of the same cameras, or None. Given, the plan is the joint adjustment
        (intrinsics and extrinsics free, their uncertainty reaching the housings'); without them the
        two-step one (in-air intrinsics taken as exact).
    :param pixel_sigma: 1-sigma of the detected board points in every image coordinate (px).
    :param estimate_water, free_extrinsics: calibrate_refractive's options of the same names.
    :param length_m, ranges_m: the bar of :func:`bar_sigma_mm` and its depths (m).
    """
    if not (np.isfinite(pixel_sigma) and pixel_sigma > 0):
        raise ValueRangeError(f"pixel sigma: expected positive pixels, got {pixel_sigma}")
    if water.count < 3:
        raise ValueRangeError(f"underwater views count: {water.count}; a flat board needs at least 3 (better 10+, at "
                              f"several distances and angles) to separate the port distance from the board distances")
    setup = _Setup(rig, board, estimate_water, free_extrinsics, joint=air is not None)
    info = _information(setup, water.poses(rig, board), air.poses(setup.air_rig, board) if air else [])
    cov = pixel_sigma**2 * _inverse(info.sum(axis=0))
    names = setup.names()
    values, sigmas = _reported(setup, names, cov)
    metadata = {**rig.metadata, "calibration": "predicted (planning.calibration_plan)",
                "parameter_covariance": {"names": names, "matrix": cov.tolist()}}
    planned = StereoRig(left=rig.left, right=rig.right, R=rig.R, T=rig.T, metadata=metadata)
    return CalibrationPlan(names=names, covariance=cov, values=values, sigmas=sigmas, rig=planned,
                           length_m=float(length_m), length_sigma_mm=bar_sigma_mm(planned, length_m, ranges_m),
                           pixel_sigma=float(pixel_sigma), method="joint" if air else "two-step", water=water, air=air)
