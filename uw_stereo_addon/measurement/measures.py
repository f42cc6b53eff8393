"""Measurements from stereo clicks and on point sets, with their uncertainty.

From clicks (ORIGINAL pixels of both images): :func:`measure_polyline` (a length is a polyline of
two points) triangulates exactly (triangulation.triangulate) and gives the length with its standard
deviation from two sources: the pixel noise of the clicks (``pixel_sigma``, px, independent per
coordinate) and the calibration's parameter covariance carried by the rig (reconstruction/uncertainty.py), added
in quadrature. The right click of a point should lie on the left click's epipolar CURVE
(:func:`epipolar_curve`, exact through the housings); :func:`curve_distance_px` says how far it is.

On point sets (m, any common frame): :func:`fit_plane` (least squares, residual statistics) and
:func:`heights_above` (signed distances to a plane).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UWStereoError
from ..geometry.rig import StereoRig
from ..io.arrays import check_last_dim
from ..reconstruction.triangulation import triangulate
from ..reconstruction.uncertainty import calibration_sigma


class MeasurementError(UWStereoError, ValueError):
    """A measurement that cannot be made from the points given."""


@dataclass(frozen=True)
class Measurement:
    """A polyline length (m) and its standard deviations (m): ``sigma_m`` in total, from the clicks'
    pixel noise and from the calibration (None when the rig carries no covariance); the points
    (N, 3) m in the left camera frame, their distance from the left camera (m), the largest ray
    gap (m) and the largest reprojection RMS (px) of the points (quality figures)."""

    length_m: float
    sigma_m: float
    sigma_pixels_m: float
    sigma_calibration_m: float | None
    points: np.ndarray
    range_m: np.ndarray
    max_gap_m: float
    max_reprojection_px: float

    @property
    def relative_sigma(self) -> float:
        return self.sigma_m / self.length_m if self.length_m > 0 else float("inf")


def polyline_length(points: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def check_in_images(rig: StereoRig, left_px: np.ndarray, right_px: np.ndarray) -> None:
    """A MeasurementError naming the points (1-based) whose pixels (N, 2) lie outside their image."""
    for side, q in (("left", left_px), ("right", right_px)):
        outside = np.flatnonzero(~getattr(rig, side).pinhole.in_image(q))
        if len(outside):
            w, h = getattr(rig, side).image_size
            raise MeasurementError(f"point(s) {', '.join(str(i + 1) for i in outside)} lie outside the {side} image "
                                   f"({w}x{h} px), e.g. at {np.round(q[outside[0]], 2).tolist()}")


def measure_polyline(rig: StereoRig, left_px, right_px, *, pixel_sigma: float = 0.3) -> Measurement:
    """Length of the polyline through the clicked points (N >= 2; left_px, right_px (N, 2))."""
    ql = check_last_dim(left_px, 2, "left_px").reshape(-1, 2)
    qr = check_last_dim(right_px, 2, "right_px").reshape(-1, 2)
    if len(ql) < 2 or len(ql) != len(qr):
        raise MeasurementError(f"a length needs 2 or more points clicked in both images, got {len(ql)} left and "
                               f"{len(qr)} right")
    check_in_images(rig, ql, qr)
    tri = triangulate(rig, ql, qr, pixel_sigma=pixel_sigma)
    if not tri.valid.all():
        bad = ", ".join(str(i + 1) for i in np.flatnonzero(~tri.valid))
        raise MeasurementError(f"point(s) {bad} do not triangulate (rays that do not meet in front of both "
                               f"cameras): check that the right click is the same feature as the left one")
    X = tri.points
    if np.any(np.linalg.norm(np.diff(X, axis=0), axis=1) < 1e-9):
        raise MeasurementError("two consecutive points are the same point: click each point once")
    length = polyline_length(X)
    # pixel part: the gradient of the length with respect to each point, through its covariance
    seg = np.diff(X, axis=0)
    unit = seg / np.linalg.norm(seg, axis=1, keepdims=True)
    grad = np.zeros_like(X)
    grad[:-1] -= unit
    grad[1:] += unit
    var_pixels = float(np.einsum("ni,nij,nj->", grad, tri.covariance, grad))
    sigma_cal = calibration_sigma(rig, lambda r: polyline_length(triangulate(r, ql, qr).points))
    var_cal = 0.0 if sigma_cal is None else float(sigma_cal) ** 2
    return Measurement(length_m=length, sigma_m=float(np.sqrt(var_pixels + var_cal)),
                       sigma_pixels_m=float(np.sqrt(var_pixels)),
                       sigma_calibration_m=None if sigma_cal is None else float(sigma_cal),
                       points=X, range_m=np.linalg.norm(X, axis=1), max_gap_m=float(np.max(tri.gap)),
                       max_reprojection_px=float(np.max(tri.reprojection_px)))


def measure_segments(rig: StereoRig, left_px, right_px, *, pixel_sigma: float = 0.3) -> list[Measurement]:
    """One :func:`measure_polyline` length per row: ``left_px``, ``right_px`` (N, 2, 2) ORIGINAL pixels
    of each row's two ends. A row that cannot be measured raises :class:`MeasurementError` naming it
    (``row 3: ...``, counted from 1)."""
    ql = check_last_dim(left_px, 2, "left_px").reshape(-1, 2, 2)
    qr = check_last_dim(right_px, 2, "right_px").reshape(-1, 2, 2)
    out = []
    for i, (left, right) in enumerate(zip(ql, qr), start=1):
        try:
            out.append(measure_polyline(rig, left, right, pixel_sigma=pixel_sigma))
        except MeasurementError as e:
            raise MeasurementError(f"row {i}: {e}") from None
    return out


@dataclass(frozen=True)
class Plane:
    """n . X = d with unit normal ``normal`` (3,) and offset ``d`` (m); residual statistics (m) of the
    points it was fitted to: RMS, mean absolute, max absolute, and their count."""

    normal: np.ndarray
    d: float
    rms_m: float
    mean_abs_m: float
    max_abs_m: float
    count: int


def fit_plane(points) -> Plane:
    """Least-squares plane through ``points`` (N >= 3, 3) m (the normal points towards the origin's
    side, i.e. the camera when the points are in a camera frame)."""
    X = check_last_dim(points, 3, "points").reshape(-1, 3)
    X = X[np.all(np.isfinite(X), axis=1)]
    if len(X) < 3:
        raise MeasurementError(f"a plane needs 3 or more points, got {len(X)}")
    centre = X.mean(axis=0)
    _, sv, Vt = np.linalg.svd(X - centre)
    if sv[1] < 1e-9 * max(sv[0], 1e-300):
        raise MeasurementError("the points lie on a line: a plane needs points spread in two directions")
    n = Vt[2]
    d = float(n @ centre)
    if d > 0:  # normal towards the origin
        n, d = -n, -d
    r = X @ n - d
    return Plane(normal=n, d=d, rms_m=float(np.sqrt(np.mean(r**2))), mean_abs_m=float(np.mean(np.abs(r))),
                 max_abs_m=float(np.max(np.abs(r))), count=len(X))


def heights_above(plane: Plane, points) -> np.ndarray:
    """Signed distances (m) of ``points`` (..., 3) from ``plane``, positive on the normal's side."""
    return check_last_dim(points, 3, "points") @ plane.normal - plane.d


@dataclass(frozen=True)
class Heights:
    """Signed heights (m) of points above a plane, the index of the point farthest from it (``top``)
    and that point's foot on the plane."""

    heights_m: np.ndarray
    top: int
    foot: np.ndarray

    @property
    def max_abs_m(self) -> float:
        return abs(float(self.heights_m[self.top]))

    @property
    def mean_abs_m(self) -> float:
        return float(np.mean(np.abs(self.heights_m)))


def heights_above_plane(normal, d: float, points) -> Heights:
    """The heights of ``points`` (N >= 1, 3) m above the plane n . X = d (unit ``normal`` (3,), as
    :class:`Plane` holds it; positive on the normal's side), e.g. a base plane kept as four numbers."""
    n = check_last_dim(normal, 3, "normal").reshape(3)
    X = check_last_dim(points, 3, "points").reshape(-1, 3)
    if len(X) == 0:
        raise MeasurementError("heights above a plane need 1 or more points, got none")
    h = X @ n - d
    top = int(np.argmax(np.abs(h)))
    return Heights(heights_m=h, top=top, foot=X[top] - h[top] * n)


@dataclass(frozen=True)
class Height:
    """Height (m) of a top point above the plane through base points and its standard deviations
    (m): in total, from the clicks' pixel noise (all points, the plane's tilt included) and from the
    calibration (None when the rig carries no covariance); the plane (with its residual statistics),
    the top point and its foot on the plane (left frame, m), quality figures."""

    height_m: float
    sigma_m: float
    sigma_pixels_m: float
    sigma_calibration_m: float | None
    plane: Plane
    top: np.ndarray
    foot: np.ndarray
    max_gap_m: float
    max_reprojection_px: float


def _height(points: np.ndarray) -> float:
    return float(heights_above(fit_plane(points[1:]), points[0]))


def measure_height(rig: StereoRig, left_px, right_px, *, pixel_sigma: float = 0.3) -> Height:
    """Height of the FIRST clicked point above the plane through the others (3 or more base points);
    left_px, right_px (N, 2) ORIGINAL pixels. Positive towards the cameras' side of the plane."""
    ql = check_last_dim(left_px, 2, "left_px").reshape(-1, 2)
    qr = check_last_dim(right_px, 2, "right_px").reshape(-1, 2)
    if len(ql) < 4 or len(ql) != len(qr):
        raise MeasurementError(f"a height needs the top point and 3 or more base points, got {len(ql)} point(s)")
    check_in_images(rig, ql, qr)
    tri = triangulate(rig, ql, qr, pixel_sigma=pixel_sigma)
    if not tri.valid.all():
        raise MeasurementError("point(s) " + ", ".join(str(i + 1) for i in np.flatnonzero(~tri.valid))
                               + " do not triangulate in the water: check the clicks")
    X = tri.points
    plane = fit_plane(X[1:])
    height = _height(X)
    # pixel part: the height's gradient with respect to every point (top and base: the plane's
    # offset and tilt), by central differences, through each point's covariance
    grad = np.zeros_like(X)
    h = 1e-6
    for i in range(len(X)):
        for k in range(3):
            d = np.zeros_like(X)
            d[i, k] = h
            grad[i, k] = (_height(X + d) - _height(X - d)) / (2 * h)
    var_pixels = float(np.einsum("ni,nij,nj->", grad, tri.covariance, grad))
    sigma_cal = calibration_sigma(rig, lambda r: _height(triangulate(r, ql, qr).points))
    var_cal = 0.0 if sigma_cal is None else float(sigma_cal) ** 2
    return Height(height_m=height, sigma_m=float(np.sqrt(var_pixels + var_cal)), sigma_pixels_m=float(np.sqrt(var_pixels)),
                  sigma_calibration_m=None if sigma_cal is None else float(sigma_cal), plane=plane, top=X[0],
                  foot=X[0] - height * plane.normal, max_gap_m=float(np.max(tri.gap)),
                  max_reprojection_px=float(np.max(tri.reprojection_px)))


