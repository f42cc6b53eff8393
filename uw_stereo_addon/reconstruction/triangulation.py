"""Triangulation of stereo matches with the exact refractive rays.

``triangulate_midpoint``: the midpoint of the closest approach of the two rays in water (exact
back-projection through both housings), and the gap between the rays as a quality figure;
``triangulate``: from there, the minimum of the exact reprojection error, with each point's
covariance from the pixel noise. Inputs are ORIGINAL (underwater) pixels; everything is in the left
camera (rig) frame, metres.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import ShapeError, ValueRangeError
from ..geometry.rig import StereoRig
from ..io.arrays import check_last_dim


def triangulate_midpoint(rig: StereoRig, left_px, right_px) -> tuple[np.ndarray, np.ndarray]:
    """Pixel pairs (..., 2) -> points (..., 3) m in the left frame and ray gaps (...) m.
    NaN where a pixel has no ray or the rays are parallel."""
    ql, qr = check_last_dim(left_px, 2, "left_px"), check_last_dim(right_px, 2, "right_px")
    a = rig.left.backproject(ql)
    b = rig.right.backproject(qr)
    # the right rays in the left frame: X_left = R^T (X_right - T)
    ob = rig.left_from_right(b.origins)
    db = b.directions @ rig.R
    oa, da = a.origins, a.directions
    w = oa - ob
    A, B, C = (da * da).sum(-1), (da * db).sum(-1), (db * db).sum(-1)
    D, E = (da * w).sum(-1), (db * w).sum(-1)
    den = A * C - B * B
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-15, (B * E - C * D) / den, np.nan)
        t = np.where(den > 1e-15, (A * E - B * D) / den, np.nan)
    pa = oa + s[..., None] * da
    pb = ob + t[..., None] * db
    return (pa + pb) / 2, np.linalg.norm(pa - pb, axis=-1)


class Triangulation(NamedTuple):
    """``points`` (N, 3) m, left camera frame; ``covariance`` (N, 3, 3) m^2 from the pixel noise;
    ``gap`` (N,) m, the closest approach of the two rays (quality: 0 for a perfect match);
    ``reprojection_px`` (N,) the RMS of the four reprojection residuals at the solution;
    ``valid`` (N,) False where there is no point (no ray, parallel rays, behind a camera or not in
    the water: the rays meet inside a housing)."""

    points: np.ndarray
    covariance: np.ndarray
    gap: np.ndarray
    reprojection_px: np.ndarray
    valid: np.ndarray


def _residuals(rig: StereoRig, X: np.ndarray, ql: np.ndarray, qr: np.ndarray) -> np.ndarray:
    """(N, 4): projected minus observed pixels, left then right."""
    a = rig.left.project(X).pixels - ql
    b = rig.right.project(rig.right_from_left(X)).pixels - qr
    return np.concatenate([a, b], axis=-1)


def _jacobian(rig: StereoRig, X: np.ndarray, r0: np.ndarray, ql, qr) -> np.ndarray:
    """(N, 4, 3) forward differences of the residuals; steps of 1e-7 of the distance (m)."""
    h = 1e-7 * np.maximum(np.linalg.norm(X, axis=-1), 0.01)
    J = np.empty(X.shape[:-1] + (4, 3))
    for k in range(3):
        dX = np.zeros_like(X)
        dX[:, k] = h
        J[:, :, k] = (_residuals(rig, X + dX, ql, qr) - r0) / h[:, None]
    return J


def in_water(rig: StereoRig, points) -> np.ndarray:
    """(N,) True where points (N, 3) m of the left frame are in front of both cameras and beyond
    both ports' outer glass surfaces (in the water)."""
    X = np.asarray(points, dtype=float).reshape(-1, 3)
    ok = np.ones(len(X), dtype=bool)
    for cam, P in ((rig.left, X), (rig.right, rig.right_from_left(X))):
        ok &= cam.in_water(P)
    return ok


def imageable(pinhole, pixels: np.ndarray) -> np.ndarray:
    """True where pixels (N, 2) are rays the camera can image: within its field of view (the image
    border's largest radius), where the distortion model holds. A pixel far outside the image (a
    typo, a wrong column) is no ray of the camera, even where the polynomial can be inverted there."""
    with np.errstate(invalid="ignore"):
        return pinhole.in_view(pinhole.backproject(pixels))


def inverse_3x3(A: np.ndarray) -> np.ndarray:
    """The inverses of a stack of 3x3 matrices (..., 3, 3) in closed form (the adjugate over the
    determinant): about 10x numpy's batched LAPACK inverse for small matrices, as exact."""
    a0, a1, a2 = A[..., :, 0], A[..., :, 1], A[..., :, 2]
    adjugate = np.stack([np.cross(a1, a2), np.cross(a2, a0), np.cross(a0, a1)], axis=-2)
    det = np.einsum("...i,...i->...", a0, adjugate[..., 0, :])
    with np.errstate(divide="ignore", invalid="ignore"):  # a singular matrix: inf/NaN, as numpy's would raise
        return adjugate / det[..., None, None]


def triangulate(rig: StereoRig, left_px, right_px, *, pixel_sigma: float = 0.3, iterations: int = 1) -> Triangulation:
    """ORIGINAL pixel pairs (N, 2) -> :class:`Triangulation`: the midpoint of the exact rays, then
    Gauss-Newton on the exact reprojection error of both images (``iterations`` steps; the midpoint
    is so close to the optimum that one step lands within a thousandth of the point's sigma), and the
    covariance of each point for an isotropic pixel noise ``pixel_sigma`` (px; one for all points or
    one per point) in every image coordinate (from the last step's Jacobian)."""
    ql = check_last_dim(left_px, 2, "left_px").reshape(-1, 2).astype(float)
    qr = check_last_dim(right_px, 2, "right_px").reshape(-1, 2).astype(float)
    if ql.shape != qr.shape:
        raise ShapeError(f"left_px and right_px: expected the same number of points, got {len(ql)} and {len(qr)}")
    sigma = np.asarray(pixel_sigma, dtype=float)
    if sigma.ndim > 1 or (sigma.ndim == 1 and len(sigma) != len(ql)):
        raise ShapeError(f"pixel_sigma: expected one value or one per point ({len(ql)}), got shape {sigma.shape}")
    if not np.all(np.isfinite(sigma) & (sigma > 0)):
        raise ValueRangeError(f"pixel_sigma: expected positive pixels, got {pixel_sigma}")
    X, gap = triangulate_midpoint(rig, ql, qr)
    valid = np.all(np.isfinite(X), axis=-1) & imageable(rig.left.pinhole, ql) & imageable(rig.right.pinhole, qr)
    valid[valid] &= in_water(rig, X[valid])
    X = np.where(valid[:, None], X, np.nan)
    idx = np.flatnonzero(valid)
    Xv, lv, rv = X[idx], ql[idx], qr[idx]
    r = _residuals(rig, Xv, lv, rv)
    JtJ = np.zeros((len(idx), 3, 3))
    for _ in range(max(int(iterations), 1)):
        J = _jacobian(rig, Xv, r, lv, rv)
        JtJ = np.einsum("nki,nkj->nij", J, J)
        step = np.linalg.solve(JtJ, np.einsum("nki,nk->ni", J, r)[..., None])[..., 0]
        X_new = Xv - step
        r_new = _residuals(rig, X_new, lv, rv)
        with np.errstate(invalid="ignore"):  # a step to where a camera cannot image the point is never better
            better = np.where(np.all(np.isfinite(r_new), axis=-1), np.sum(r_new**2, axis=-1), np.inf) < np.sum(r**2, axis=-1)
        Xv = np.where(better[:, None], X_new, Xv)
        r = np.where(better[:, None], r_new, r)
    cov = np.full((len(ql), 3, 3), np.nan)
    sigma = np.broadcast_to(sigma, (len(ql),))
    cov[idx] = inverse_3x3(JtJ) * sigma[idx, None, None] ** 2
    X[idx] = Xv
    good = np.all(np.isfinite(X), axis=-1)
    good[good] &= in_water(rig, X[good])
    valid &= good
    X[~valid] = np.nan
    rms = np.full(len(ql), np.nan)
    rms[idx] = np.sqrt(np.mean(r**2, axis=-1))
    return Triangulation(X, cov, gap, rms, valid)


def point_sigma(rig: StereoRig, tri: Triangulation, left_px, right_px) -> tuple[np.ndarray, bool]:
    """Standard deviations (N, 3) m of the X, Y, Z (left camera frame) of ``tri``, the
    :func:`triangulate` result of the ORIGINAL pixel pairs ``left_px``, ``right_px`` (N, 2): the pixel
    noise's share (from ``tri.covariance``) and, where the rig carries the calibration's covariance,
    the calibration's share, added in quadrature per coordinate; and whether that second share is in."""
    from .uncertainty import calibration_sigma

    sig = np.sqrt(np.diagonal(tri.covariance, axis1=1, axis2=2))
    sig_cal = calibration_sigma(rig, lambda r: triangulate(r, left_px, right_px).points)
    if sig_cal is None:
        return sig, False
    return np.sqrt(sig**2 + sig_cal**2), True
