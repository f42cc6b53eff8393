"""The exact adjustment of a multi-pair model: the poses of all pairs and all scene points refined
together against their ORIGINAL pixels through the exact refractive projection of both housings,
the calibrated rig held fixed: a bundle adjustment (Levenberg-Marquardt on the points' Schur
complement, the pairs' poses solved first; a Huber loss by reweighting).

COLMAP registers the pairs on the rectified virtual pinhole views; those views are exact at one
distance only for cameras behind flat ports (not single-viewpoint cameras), so its poses carry the
rectification's residual. Here nothing but the exact model of the housings is used.

Frames and units: metres; every pose is ``left_from_reference`` (4x4: a pair's left camera frame
from the reference pair's left camera frame, which stays the identity); points in the reference
frame; pixels in the ORIGINAL images (OpenCV convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry.rig import StereoRig
from .triangulation import inverse_3x3

STEP_M = 1e-6  # the finite-difference step of the projection's derivative (the projection is smooth)
TERMS_AT_ONCE = 200_000  # Schur complement terms (6x6) computed together: ~60 MB of temporaries
EXPLICIT_TERMS = 5_000_000  # up to this many terms the reduced system is formed (sparse), beyond it applied
CG_TOLERANCE, CG_ITERATIONS = 1e-8, 2000  # the implicit system's conjugate gradients
DENSE_POSES = 1500  # the implicit system's pose sigmas: S formed densely once, up to this many free poses
# Levenberg-Marquardt's damping (times each diagonal): its least once steps succeed, and where it starts again
# after a failed step. A long transect bends at a relative stiffness of ~(1 / pairs)^4 (1e-11 at 500 pairs): a
# damping above that leaves the bend in place step after step
MIN_DAMPING, RETRY_DAMPING = 1e-15, 1e-9
ITERATIONS = 50  # Levenberg-Marquardt's steps at most


@dataclass(frozen=True)
class Observations:
    """``pair`` (M,) index of the pair each observation belongs to, ``right`` (M,) bool: seen by
    its right camera (else its left), ``point`` (M,) index of the scene point, ``pixels`` (M, 2)
    ORIGINAL pixels."""

    pair: np.ndarray
    right: np.ndarray
    point: np.ndarray
    pixels: np.ndarray


@dataclass(frozen=True)
class Adjusted:
    """The adjusted ``poses`` (P, 4, 4) left_from_reference, ``points`` (N, 3) m in the reference
    frame, each observation's final reprojection error (M,) px (NaN: not imaged), the RMS over the
    inliers (px), the iterations taken and each pose's 1-sigma (from the residuals' scatter)."""

    poses: np.ndarray
    points: np.ndarray
    errors_px: np.ndarray
    rms_px: float
    iterations: int
    pose_sigma: np.ndarray  # (P, 6): 1-sigma of each pose's rotation (rad, small angles) and translation (m)


def _project(rig: StereoRig, X_left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Pixels of points ``X_left`` (M, 3), in their pair's left camera frame, in the left or (where
    ``right``) the right image; NaN where a camera cannot image the point."""
    px = np.full((len(X_left), 2), np.nan)
    if (~right).any():
        p = rig.left.project(X_left[~right])
        px[~right] = np.where(p.valid[:, None], p.pixels, np.nan)
    if right.any():
        p = rig.right.project(rig.right_from_left(X_left[right]))
        px[right] = np.where(p.valid[:, None], p.pixels, np.nan)
    return px


def _mv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """M @ v for stacks of small matrices (K, i, j) and vectors (K, j) -> (K, i)."""
    return (M @ v[..., None])[..., 0]


def _sum_by(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n, ...) the sums of ``values`` (K, ...) over each ``index`` (K,) in 0..n-1 (np.bincount per
    component: several times faster than np.add.at)."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(index, weights=flat[:, k], minlength=n) for k in range(flat.shape[1])], axis=-1)
    return out.reshape((n,) + values.shape[1:])


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]x of each v (M, 3): (M, 3, 3) with [v]x w = v x w."""
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1), np.stack([v[:, 2], z, -v[:, 0]], -1),
                     np.stack([-v[:, 1], v[:, 0], z], -1)], axis=-2)


def adjust(rig: StereoRig, obs: Observations, poses: np.ndarray, points: np.ndarray, *,
           reference: int = 0, loss_scale_px: float = 1.0, iterations: int = ITERATIONS) -> Adjusted:
    """Refine ``poses`` (P, 4, 4) and ``points`` (N, 3) (first guesses, e.g. COLMAP's) against
    ``obs``; pose ``reference`` is held at the identity (the model's frame), the rig's baseline
    gives the scale. A Huber loss of ``loss_scale_px`` keeps mismatches from pulling."""
    P, N, M = len(poses), len(points), len(obs.pair)
    R, t = np.array([p[:3, :3] for p in poses]), np.array([p[:3, 3] for p in poses])
    X = np.array(points, dtype=float)
    free = np.array([p != reference for p in range(P)])
    # each (pair, point) combination once: the blocks that couple a pair's pose with a point
    combo, combo_of = np.unique(np.column_stack([obs.pair, obs.point]), axis=0, return_inverse=True)
    combo_of = combo_of.ravel()
    cp, cj = combo[:, 0], combo[:, 1]
    keep = np.flatnonzero(free)
    # the Schur complement has a term for every two pairs that see the same point: k^2 for a point
    # seen by k pairs; where that is too many (a stationary rig: every pair sees every point), the
    # system is applied without being formed (conjugate gradients)
    explicit = int(np.sum(np.bincount(cj, minlength=N).astype(np.int64) ** 2)) <= EXPLICIT_TERMS
    if explicit:
        a, b = _same_point_pairs(np.arange(len(combo)), cj)
        system = _PoseSystem(P, cp[a], cp[b], keep)

    def reduced(Hxx, gx, Hpp, gp, E, lam):
        """The points eliminated (Schur complement): (Hxx^-1, E Hxx^-1, the free poses' system (sparse,
        or applied implicitly), its right-hand side), each block damped by ``lam`` times its diagonal."""
        Hinv = inverse_3x3(Hxx + lam * (np.eye(3) * (Hxx.diagonal(axis1=1, axis2=2)[:, None, :] + 1e-12)))
        F = E @ Hinv[cj]
        damped = Hpp + lam * np.eye(6) * (Hpp.diagonal(axis1=1, axis2=2)[:, None, :] + 1e-12)
        g = gp.copy()
        g -= _sum_by(cp, _mv(F, gx[cj]), P)
        if not explicit:
            return Hinv, F, _ImplicitSchur(damped, E, F, cp, cj, keep, N), g
        return Hinv, F, system.matrix(lambda k: -(F[a[k]] @ E[b[k]].transpose(0, 2, 1)), damped), g

    def residuals(R, t, X):
        X_left = _mv(R[obs.pair], X[obs.point]) + t[obs.pair]
        return X_left, _project(rig, X_left, obs.right) - obs.pixels

    def cost(r):
        e = np.linalg.norm(r, axis=1)
        ok = np.isfinite(e)
        k = loss_scale_px
        return float(np.sum(np.where(e[ok] <= k, 0.5 * e[ok] ** 2, k * e[ok] - 0.5 * k * k))) + 1e6 * np.sum(~ok)

    def normal_equations(R, t, X_left, r):
        """Weights and the blocks of J^T W J and J^T W r (points, poses, their coupling)."""
        ok = np.all(np.isfinite(r), axis=1)
        e = np.linalg.norm(np.where(ok[:, None], r, 0.0), axis=1)
        w = np.where(ok, np.minimum(1.0, loss_scale_px / np.maximum(e, 1e-12)), 0.0)  # Huber as reweighting
        D = np.zeros((M, 2, 3))  # d pixels / d X_left
        for c in range(3):
            step = np.zeros(3)
            step[c] = STEP_M
            D[:, :, c] = (_project(rig, X_left + step, obs.right) - (r + obs.pixels)) / STEP_M
        D = np.where(ok[:, None, None] & np.all(np.isfinite(D), axis=(1, 2))[:, None, None], D, 0.0)
        rw = np.where(ok[:, None], r, 0.0)
        A = D @ R[obs.pair]  # d pixels / d point
        B = np.concatenate([-D @ _skew(X_left - t[obs.pair]), D], axis=2)  # d pixels / d (rotation, translation)
        B[~free[obs.pair]] = 0.0
        At, Bt = (w[:, None, None] * A).transpose(0, 2, 1), (w[:, None, None] * B).transpose(0, 2, 1)
        Hxx = _sum_by(obs.point, At @ A, N)
        gx = _sum_by(obs.point, _mv(At, rw), N)
        Hpp = _sum_by(obs.pair, Bt @ B, P)
        gp = _sum_by(obs.pair, _mv(Bt, rw), P)
        E = _sum_by(combo_of, Bt @ A, len(combo))
        return w, Hxx, gx, Hpp, gp, E

    X_left, r = residuals(R, t, X)
    current, lam, done = cost(r), 1e-3, 0
    for done in range(1, iterations + 1):
        _, Hxx, gx, Hpp, gp, E = normal_equations(R, t, X_left, r)
        while True:  # Levenberg-Marquardt: damp until the step lowers the cost
            Hinv, _, Sr, g = reduced(Hxx, gx, Hpp, gp, E, lam)
            dp = np.zeros((P, 6))
            if len(keep):
                dp[keep] = Sr.solve(-g[keep].ravel()).reshape(-1, 6)
            rhs = gx.copy()
            rhs += _sum_by(cj, _mv(E.transpose(0, 2, 1), dp[cp]), N)
            dx = -_mv(Hinv, rhs)
            R_new = Rotation.from_rotvec(dp[:, :3]).as_matrix() @ R
            t_new = t + dp[:, 3:]
            X_new = X + dx
            X_left_new, r_new = residuals(R_new, t_new, X_new)
            new = cost(r_new)
            if new < current:
                improvement = (current - new) / max(current, 1e-300)
                R, t, X, X_left, r, current = R_new, t_new, X_new, X_left_new, r_new, new
                lam = max(lam / 3, MIN_DAMPING)
                break
            lam = max(lam * 5, RETRY_DAMPING)
            if lam > 1e8:
                improvement = 0.0
                break
        if improvement < 1e-10:
            break
    adjusted = np.tile(np.eye(4), (P, 1, 1))
    adjusted[:, :3, :3], adjusted[:, :3, 3] = R, t
    errors = np.linalg.norm(r, axis=1)
    inliers = np.isfinite(errors) & (errors < 3 * loss_scale_px)
    rms = float(np.sqrt(np.mean(errors[inliers] ** 2))) if inliers.any() else float("nan")
    # each pose's 1-sigma from the final normal equations and the residuals' own scatter
    w, Hxx, gx, Hpp, gp, E = normal_equations(R, t, X_left, r)
    dof = max(2 * int(np.sum(w > 0)) - 6 * len(keep) - 3 * N, 1)
    scatter = float(np.sum(w * np.where(np.isfinite(errors), errors, 0.0) ** 2)) / dof
    sigma = np.zeros((P, 6))
    if len(keep):
        Sr = reduced(Hxx, gx, Hpp, gp, E, 0.0)[2]
        sigma[keep] = np.sqrt(np.clip(Sr.inverse_diagonal() * scatter, 0, None)).reshape(-1, 6)
    return Adjusted(adjusted, X, errors, rms, done, sigma)


def _same_point_pairs(combos: np.ndarray, cj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): every ordered pair of the (pair, point) combinations ``combos`` that share a point
    (``cj``: each combination's point), itself included."""
    order = combos[np.argsort(cj[combos], kind="stable")]
    _, starts, counts = np.unique(cj[order], return_index=True, return_counts=True)
    lengths = np.repeat(counts, counts)  # each combination pairs with all of its point's
    a = np.repeat(order, lengths)
    within = np.arange(len(a)) - np.repeat(np.cumsum(lengths) - lengths, lengths)  # 0 .. its point's count - 1
    return a, order[np.repeat(np.repeat(starts, counts), lengths) + within]


class _ImplicitSchur:
    """The free poses' reduced system S = D - sum over points of F_c E_c'^T, applied to a vector
    without being formed (O(combinations) per product, not O(k^2) per point), solved by conjugate
    gradients with its 6x6 diagonal blocks as the preconditioner."""

    def __init__(self, damped, E, F, cp, cj, keep, N):
        self.damped, self.E, self.F, self.cp, self.cj, self.keep, self.N = damped, E, F, cp, cj, keep, N
        self.P = len(damped)
        # a point's combination with a pose meets only itself there: the diagonal blocks are O(combinations)
        self.diagonal = (damped - _sum_by(cp, F @ E.transpose(0, 2, 1), self.P))[keep]

    def apply(self, v: np.ndarray) -> np.ndarray:
        full = np.zeros((self.P, 6))
        full[self.keep] = v.reshape(-1, 6)
        u = _sum_by(self.cj, _mv(self.E.transpose(0, 2, 1), full[self.cp]), self.N)
        return (_mv(self.damped, full) - _sum_by(self.cp, _mv(self.F, u[self.cj]), self.P))[self.keep].ravel()

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        from scipy.sparse.linalg import LinearOperator, cg

        n = len(rhs)
        blocks = np.linalg.inv(self.diagonal)
        A = LinearOperator((n, n), matvec=self.apply, dtype=float)
        M = LinearOperator((n, n), matvec=lambda v: _mv(blocks, v.reshape(-1, 6)).ravel(), dtype=float)
        x, _ = cg(A, rhs, rtol=CG_TOLERANCE, maxiter=CG_ITERATIONS, M=M)
        return x

    def inverse_diagonal(self) -> np.ndarray:
        """The diagonal of S^-1: S formed once, dense, a chunk of points at a time (NaN beyond
        DENSE_POSES free poses: their variances are not computed)."""
        k = len(self.keep)
        if k > DENSE_POSES:
            return np.full(6 * k, np.nan)
        where = np.full(self.P, -1)
        where[self.keep] = np.arange(k)
        S = np.zeros((k * k, 6, 6))
        S[np.arange(k) * (k + 1)] += self.diagonal  # with the terms of a == b (where first == second) below
        counts = np.bincount(self.cj, minlength=self.N).astype(np.int64)
        group = np.cumsum(counts**2) // TERMS_AT_ONCE  # points whose terms are computed together
        by_point = np.argsort(self.cj, kind="stable")
        for combos in np.split(by_point, np.flatnonzero(np.diff(group[self.cj[by_point]])) + 1):
            a, b = _same_point_pairs(combos, self.cj)
            a, b = a[self.cp[a] != self.cp[b]], b[self.cp[a] != self.cp[b]]  # the diagonal blocks are in already
            i, j = where[self.cp[a]], where[self.cp[b]]
            used = (i >= 0) & (j >= 0)
            S -= _sum_by(i[used] * k + j[used], self.F[a[used]] @ self.E[b[used]].transpose(0, 2, 1), k * k)
        dense = S.reshape(k, k, 6, 6).transpose(0, 2, 1, 3).reshape(6 * k, 6 * k)
        return np.diag(np.linalg.inv(dense))


class _PoseSystem:
    """The reduced system of the free poses as a sparse matrix: only the 6x6 blocks of pose pairs
    that see a common point are stored (a transect's band), so its memory and solve time grow with
    the pairs, not their square. ``first``, ``second`` (K,): the two poses of each term that the
    Schur complement adds; ``keep``: the free poses, in the order of the system's unknowns."""

    def __init__(self, P: int, first: np.ndarray, second: np.ndarray, keep: np.ndarray):
        key = np.concatenate([first * P + second, np.arange(P) * (P + 1)])  # every pose's own block too
        blocks, of = np.unique(key, return_inverse=True)
        self.block, self.diagonal = of[:len(first)], of[len(first):]
        where = np.full(P, -1)
        where[keep] = np.arange(len(keep))
        row, col = where[blocks // P], where[blocks % P]
        self.used = (row >= 0) & (col >= 0)
        r, c = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
        self.rows = (6 * row[self.used, None, None] + r).ravel()
        self.cols = (6 * col[self.used, None, None] + c).ravel()
        self.size = 6 * len(keep)
        self.count = len(blocks)

    def matrix(self, terms, diagonal: np.ndarray) -> "_SparseSystem":
        """The system from the Schur terms, ``terms(idx)`` -> (len(idx), 6, 6) for term indices
        ``idx`` (``first``, ``second`` order; asked for TERMS_AT_ONCE at a time: a point seen by k
        pairs adds k^2 terms), and each pose's own block (P, 6, 6)."""
        from scipy.sparse import csc_matrix

        values = np.zeros((self.count, 6, 6))
        for start in range(0, len(self.block), TERMS_AT_ONCE):
            idx = np.arange(start, min(len(self.block), start + TERMS_AT_ONCE))
            values += _sum_by(self.block[idx], terms(idx), self.count)
        values[self.diagonal] += diagonal
        return _SparseSystem(csc_matrix((values[self.used].ravel(), (self.rows, self.cols)),
                                        shape=(self.size, self.size)))


class _SparseSystem:
    """The formed pose system (CSC ``matrix``), solved by sparse LU; the same methods as
    :class:`_ImplicitSchur`."""

    def __init__(self, matrix):
        self.matrix = matrix

    def toarray(self) -> np.ndarray:
        return self.matrix.toarray()

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        from scipy.sparse.linalg import splu

        return splu(self.matrix).solve(rhs)

    def inverse_diagonal(self, chunk: int = 600) -> np.ndarray:
        """The diagonal of S^-1 (the poses' variances), a chunk of columns at a time."""
        from scipy.sparse.linalg import splu

        lu, n = splu(self.matrix), self.matrix.shape[0]
        out = np.empty(n)
        for start in range(0, n, chunk):
            stop = min(n, start + chunk)
            unit = np.zeros((n, stop - start))
            unit[np.arange(start, stop), np.arange(stop - start)] = 1.0
            out[start:stop] = lu.solve(unit)[np.arange(start, stop), np.arange(stop - start)]
        return out
