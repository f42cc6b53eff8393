"""The solver of the refractive bundle adjustment: a robust (soft-L1) Levenberg-Marquardt on the small
normal equations, which rejects steps that leave the valid camera models, and the parameter
covariance at the solution (classical and cluster-robust, the larger per parameter).

Residuals are stacked 2-D pixel residuals (x, y per point), px; parameters in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CameraModelError, HousingGeometryError


@dataclass(frozen=True)
class Solution:
    x: np.ndarray
    cost: float
    iterations: int
    converged: bool



def soft_l1_weights(r: np.ndarray, f_scale: float) -> np.ndarray:
    """IRLS weights of the soft-L1 loss rho(z) = 2 (sqrt(1 + z) - 1), z = (r / f_scale)^2, per
    2-D residual (both coordinates of a point share the weight of its distance)."""
    z = (r.reshape(-1, 2) ** 2).sum(axis=1) / f_scale**2
    return np.repeat(1.0 / np.sqrt(1.0 + z), 2)



def levenberg_marquardt(residuals, jacobian, p0, *, f_scale: float, max_iterations: int = 100,
                        xtol: float = 1e-12) -> Solution:
    """Robust (soft-L1, by iteratively reweighted least squares) Levenberg-Marquardt on the normal
    equations, which are small here (globals + 6 per view) however many points there are."""
    def cost(r):
        z = (r.reshape(-1, 2) ** 2).sum(axis=1) / f_scale**2
        return float(f_scale**2 * np.sum(np.sqrt(1.0 + z) - 1.0))

    p, r = np.asarray(p0, dtype=float), residuals(p0)
    c, lam = cost(r), 1e-3
    for it in range(1, max_iterations + 1):
        J = jacobian(p)
        w = soft_l1_weights(r, f_scale)
        A = J.T @ (w[:, None] * J)
        g = J.T @ (w * r)
        while True:
            try:
                step = -np.linalg.solve(A + lam * np.diag(np.diag(A)), g)
            except np.linalg.LinAlgError:
                step = np.full_like(p, np.nan)
            if not np.all(np.isfinite(step)):
                return Solution(p, c, it, False)
            try:
                r_new = residuals(p + step)
                c_new = cost(r_new)
            except (CameraModelError, HousingGeometryError):  # the step left the valid models (a non-invertible
                # distortion, a water index below 1, ...)
                c_new = np.inf
            if c_new <= c:
                p, r, c, lam = p + step, r_new, c_new, max(lam / 3.0, 1e-12)
                break
            lam *= 4.0
            if lam > 1e12:
                return Solution(p, c, it, True)  # no step lowers the cost: a minimum
        if np.max(np.abs(step) / (1e-3 + np.abs(p))) < xtol:
            return Solution(p, c, it, True)
    return Solution(p, c, max_iterations, False)



def covariance(J: np.ndarray, r: np.ndarray, view_of_row: np.ndarray, n_params: int) -> np.ndarray:
    """Parameter covariance: the larger (per parameter) of the classical (J^T J)^-1 s^2 and the
    cluster-robust (sandwich) estimate with the views as clusters. Detection errors are correlated
    within an image (a slightly mis-modelled blur, a board's foreshortening), which the classical
    estimate, assuming independent points, misses: on renders it made port distances look 2-3x more
    certain than they were. The sandwich B (sum_v s_v s_v^T) B, B = (J^T J)^-1, s_v = J_v^T r_v,
    makes no assumption about the errors within a view (small-sample factor V / (V - 1))."""
    dof = max(len(r) - n_params, 1)
    bread = np.linalg.pinv(J.T @ J)  # pinv: an undetermined direction gets sigma 0, flagged by the caller
    classical = bread * (float(r @ r) / dof)
    views = np.unique(view_of_row)
    if len(views) < 8:  # too few clusters for the sandwich to mean anything
        return classical
    scores = np.zeros((len(views), J.shape[1]))
    np.add.at(scores, np.searchsorted(views, view_of_row), J * r[:, None])
    robust = bread @ (scores.T @ scores) @ bread * (len(views) / (len(views) - 1))
    # per parameter the larger variance, keeping the classical correlations
    scale = np.sqrt(np.maximum(np.diag(robust), np.diag(classical)) / np.maximum(np.diag(classical), 1e-300))
    return classical * np.outer(scale, scale)

