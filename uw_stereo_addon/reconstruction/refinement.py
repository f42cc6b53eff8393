"""Photometric sub-pixel refinement of dense matches through the exact refractive projection.

SGBM's disparities lock towards whole pixels (its sub-pixel step is a parabola through three costs),
which leaves every pair of a slanted surface with its own depth offset (up to 1.3 mm at 2 m). Here
each dense point is re-fitted in the ORIGINAL images: a small plane patch around the point, with
the mesh's smoothed normal, is seen by the left image on its own pixel grid and projected exactly
through both housings into the right image; the patch's depth along the left pixel's ray is moved
until the two images agree (least squares on each patch's zero-mean, unit-variance intensities:
normalised cross-correlation), by Gauss-Newton with step halving on all points at once (in blocks, on threads).

The exact projection is evaluated only at a 3x3 grid of control rays per patch (corners, edge
middles and centre); the right-image position of every other patch pixel is the biquadratic
interpolation of those nine (within 1e-3 px of the exact projection: tests/core/test_refinement.py).

Frames and units: points in metres in the LEFT camera frame (OpenCV); pixels are ORIGINAL pixels.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError
from ..geometry.rig import StereoRig
from ..imaging.sampling import sample_bilinear
from ..io.arrays import check_last_dim

#: the forward-difference step of the depth along the ray (m per m of depth): ~0.001 px of disparity
DEPTH_STEP = 1e-5
#: a point is settled once a step moves its right match by less than this (px)
SETTLED_PX = 2e-3
#: the patch: (2 HALF_PX + 1)^2 left pixels (3 gives about 1.2x the error at 1600x1200, 2.5 m)
HALF_PX = 4
#: rings of mesh neighbours over which the patches' normals are smoothed (their tilt matters: with
#: the raw SGBM mesh's normals, 13 deg off in the median, the errors are about 1.6x larger)
NORMAL_RINGS = 4
#: a refinement that moves the right match farther than this (px) went to another minimum
MAX_SHIFT_PX = 1.5
#: the fit's sigma (from the residual spread, as if the patch's pixels were independent) times this:
#: neighbouring pixels' residuals are correlated. Tuned on the 800x600 sample specimen plate
#: (standardised error spread 1.94 before), reported on the 1600x1200 surfaces by
#: benchmarks/reconstruction.py
SIGMA_SCALE = 1.94
#: points refined together (a block per thread): large enough that numpy, not Python, does the work
#: (512 takes 1.7x the time of 4096 on 2 cores), small enough to keep each block's temporaries ~50 MB
BLOCK = 4096
#: at most this many blocks at once (each holds its temporaries, ~50 MB)
MAX_THREADS = 8


@dataclass(frozen=True)
class Refinement:
    """``points`` (N, 3) m, left frame (NaN where ``valid`` is False); ``normals`` (N, 3) unit, the
    patch planes' normals used (given, or facing the left camera; towards it); ``sigma_m`` (N,) the
    1-sigma of each point along its normal from the image noise (the fit's residual spread);
    ``correlation`` (N,) the normalised cross-correlation of the two patches at the fit (1 =
    identical); ``shift_px`` (N,) how far the refinement moved the right match; ``valid`` (N,) False
    where a patch left an image (or the right camera's view) or had no texture. A point still
    moving after the last step is kept where it got to (each step taken made the patches agree
    better)."""

    points: np.ndarray
    normals: np.ndarray
    sigma_m: np.ndarray
    correlation: np.ndarray
    shift_px: np.ndarray
    valid: np.ndarray


def _lagrange_weights(offsets: np.ndarray, half: float) -> np.ndarray:
    """(P, 9) weights of the biquadratic interpolation through nodes (-half, 0, half)^2 (row-major:
    v outer, u inner) at patch offsets (P, 2) (u, v)."""
    def basis(t):
        s = t / half
        return np.stack([s * (s - 1) / 2, 1 - s * s, s * (s + 1) / 2], -1)

    bu, bv = basis(offsets[:, 0]), basis(offsets[:, 1])
    return np.einsum("pi,pj->pij", bv, bu).reshape(len(offsets), 9)


def _patch(half_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A patch's pixel offsets (P, 2) (u, v; v outer), its biquadratic weights (P, 9) and its 9
    control offsets (9, 2): corners, edge middles and centre (index 4)."""
    g = np.arange(-half_px, half_px + 1, dtype=float)
    offsets = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    nodes = np.array([[u, v] for v in (-half_px, 0, half_px) for u in (-half_px, 0, half_px)], float)
    return offsets, _lagrange_weights(offsets, float(half_px)), nodes


def _normalised(values: np.ndarray):
    """Per row (a patch): (values - mean) / std, and the std."""
    centred = values - values.mean(axis=1, keepdims=True)
    std = np.sqrt((centred * centred).mean(axis=1))
    return centred / np.where(std > 1e-12, std, np.nan)[:, None], std


def vertex_normals(points: np.ndarray, faces: np.ndarray, *, rings: int = 0) -> np.ndarray:
    """Unit normals (N, 3) of a mesh's vertices ``points`` (N, 3) from its ``faces`` (F, 3): the
    area-weighted mean of the faces' normals, then ``rings`` times the mean over each vertex's faces
    of their vertices' normals (smoothing over that many rings of neighbours); oriented towards the
    left camera (the origin); NaN for vertices in no face."""
    tri = points[faces]
    face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    for ring in range(rings + 1):
        normals = np.zeros_like(points)
        for k in range(3):
            np.add.at(normals, faces[:, k], face_normals)
        with np.errstate(invalid="ignore", divide="ignore"):
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        if ring < rings:  # a vertex of degenerate faces only has no normal: it adds nothing to its neighbours
            face_normals = np.nan_to_num(normals)[faces].sum(axis=1)
    flip = np.einsum("ni,ni->n", normals, points) > 0
    normals[flip] *= -1
    return normals


def refine_surface(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, left_px, points: np.ndarray,
                   faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A dense mesh's vertices ``points`` (N, 3) m (left frame; seen at ORIGINAL left pixels
    ``left_px``, with triangles ``faces``) refined by :func:`refine_points` with the mesh's smoothed
    normals: (points (N, 3), sigma_m (N,)); a point whose refinement failed or jumped farther than
    MAX_SHIFT_PX keeps its place and has sigma NaN."""
    normals = vertex_normals(points, faces, rings=NORMAL_RINGS)
    fit = refine_points(rig, left_image, right_image, left_px, points, normals)
    good = fit.valid & (fit.shift_px <= MAX_SHIFT_PX)
    return np.where(good[:, None], fit.points, points), np.where(good, fit.sigma_m, np.nan)


def refine_points(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, left_px, points, normals=None, *,
                  half_px: int = HALF_PX, iterations: int = 8) -> Refinement:
    """Refine dense points ``points`` (N, 3) m (left frame) seen at ORIGINAL left pixels ``left_px``
    (N, 2) against the ORIGINAL grey images: each is the centre of a plane patch of (2 half_px + 1)^2
    left pixels with the given unit ``normals`` (N, 3) (e.g. :func:`vertex_normals` of the dense
    mesh; default, or NaN: facing the left camera), moved along its left ray, by at most
    ``iterations`` Gauss-Newton steps. Returns :class:`Refinement`."""
    import cv2

    q = check_last_dim(left_px, 2, "left_px").reshape(-1, 2).astype(float)
    X0 = check_last_dim(points, 3, "points").reshape(-1, 3).astype(float)
    N0 = np.full_like(X0, np.nan) if normals is None else check_last_dim(normals, 3, "normals").reshape(-1, 3)
    if not len(q) == len(X0) == len(N0):
        raise ShapeError(f"left_px, points and normals: expected one per point, got {len(q)}, {len(X0)} and {len(N0)}")
    L, R = (np.asarray(image, np.float32) for image in (left_image, right_image))
    gradient = np.ascontiguousarray(np.stack(np.gradient(R)[::-1], -1))  # (H, W, 2): d/dx, d/dy
    patch = _patch(half_px)

    def block(i):
        return _refine_block(rig, L, R, gradient, patch, q[i:i + BLOCK], X0[i:i + BLOCK], N0[i:i + BLOCK], iterations)

    # as many threads as OpenCV's (the cores; 1 in a survey's worker): numpy lets go of the GIL in its array work
    with ThreadPoolExecutor(max_workers=min(max(cv2.getNumThreads(), 1), MAX_THREADS)) as pool:
        parts = list(pool.map(block, range(0, len(q), BLOCK)))
    if not parts:  # no points
        return Refinement(np.zeros((0, 3)), np.zeros((0, 3)), *np.zeros((3, 0)), np.zeros(0, bool))
    return Refinement(*(np.concatenate(field) for field in zip(*parts)))


def _gradient_at(gradient: np.ndarray, px: np.ndarray) -> np.ndarray:
    """The image gradient (H, W, 2) at ``px`` (..., 2) by cv2.remap: its positions are quantised to
    1/32 px, which only the Gauss-Newton steps see (the residuals are sampled exactly), 0 outside."""
    import cv2

    maps = np.nan_to_num(px.reshape(-1, px.shape[-2], 2), nan=-1.0).astype(np.float32)  # (points, patch, 2)
    out = cv2.remap(gradient, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return out.reshape(px.shape)


def _sampled(image: np.ndarray, px: np.ndarray) -> np.ndarray:
    """:func:`sample_bilinear` of ``image`` at ``px`` (M, P, 2) -> (M, P)."""
    return sample_bilinear(image, px.reshape(-1, 2)).reshape(px.shape[:-1])


def _refine_block(rig, left, right, gradient, patch, q, X0, N0, iterations) -> tuple:
    """:func:`refine_points` of one block of points (the fields of :class:`Refinement`): the grey
    images ``left``, ``right`` (H, W), the right one's ``gradient`` (H, W, 2), the :func:`_patch`."""
    offsets, W, nodes = patch
    P = len(offsets)
    rays = rig.left.backproject(q[:, None, :] + nodes[None])  # (N, 9): the patch's control rays
    O, D = rays.origins, rays.directions
    a, _ = _normalised(_sampled(left, q[:, None, :] + offsets[None]))
    normal = np.where(np.all(np.isfinite(N0), axis=1)[:, None], N0, -D[:, 4])
    # the control points on the plane through the centre ray's point at depth lam along it:
    # X_c = O_c + (base_c + lam * slope_c) D_c, linear in lam
    along = np.einsum("nci,ni->nc", D, normal)
    base = np.einsum("nci,ni->nc", O[:, 4:5] - O, normal) / along
    slope = np.einsum("ni,ni->n", D[:, 4], normal)[:, None] / along
    lam = np.einsum("ni,ni->n", X0 - O[:, 4], D[:, 4])

    def right_controls(idx, depth):
        X = O[idx] + (base[idx] + depth[:, None] * slope[idx])[..., None] * D[idx]
        seen = rig.right.project(rig.right_from_left(X))  # (M, 9): none where the right camera cannot see it
        return np.where(seen.valid[..., None], seen.pixels, np.nan)

    def evaluate(idx, depth):
        """Residuals (M, P), the normalised right patch, its std, the right gradients (M, P, 2) and
        the controls' right pixels (M, 9, 2)."""
        controls = right_controls(idx, depth)
        pos = np.matmul(W, controls)
        b, std = _normalised(_sampled(right, pos))
        return a[idx] - b, b, std, _gradient_at(gradient, pos), controls

    n = len(q)
    everyone = np.arange(n)
    r, b, std, grad, controls = evaluate(everyone, lam)
    start = controls[:, 4].copy()
    cost = np.sum(r**2, axis=1)
    shrink = np.ones(n)  # a refused step is tried again at half the length, then a quarter: then settled
    hessian = np.full(n, np.nan)
    active = np.flatnonzero(np.isfinite(cost))
    # how each patch pixel moves in the right image per metre of depth, at the start: a step moves
    # it by a fraction of a pixel, over which this motion changes by far less than the fit needs
    h = DEPTH_STEP * lam[active]
    motion = np.full((n, P, 2), np.nan, np.float32)
    motion[active] = np.matmul(W, (right_controls(active, lam[active] + h) - controls[active]) / h[:, None, None])
    for _ in range(iterations):
        if len(active) == 0:
            break
        d = lam[active]
        dpos = motion[active]
        J = np.sum(grad[active] * dpos, axis=-1)  # d(right intensity)/d(depth), (M, P)
        J -= J.mean(axis=1, keepdims=True)
        bb = b[active]
        J = -(J - bb * (bb * J).mean(axis=1, keepdims=True)) / std[active, None]  # of the residual a - b
        H = np.sum(J * J, axis=1)
        hessian[active] = H
        with np.errstate(invalid="ignore", divide="ignore"):  # H = 0: a patch with no texture
            step = -np.sum(J * r[active], axis=1) / H * shrink[active]
        ok = np.isfinite(step)
        step[~ok] = 0.0
        r_t, b_t, std_t, grad_t, controls_t = evaluate(active, d + step)
        cost_t = np.sum(r_t**2, axis=1)
        with np.errstate(invalid="ignore"):
            better = ok & np.isfinite(cost_t) & (cost_t < cost[active])
        # settled: the step (taken or not) would move the right match by less than SETTLED_PX, or
        # a third shorter try failed too (the images' interpolation, not the model, is what is left)
        settled = ((np.abs(step) * np.linalg.norm(dpos[:, P // 2], axis=1) < SETTLED_PX)
                   | (~better & (shrink[active] <= 0.25)))
        moved = active[better]
        lam[moved], cost[moved] = d[better] + step[better], cost_t[better]
        r[moved], b[moved], std[moved], grad[moved], controls[moved] = (r_t[better], b_t[better], std_t[better],
                                                                        grad_t[better], controls_t[better])
        shrink[active] = np.where(better, 1.0, shrink[active] / 2)
        active = active[~settled]
    X = O[:, 4] + lam[:, None] * D[:, 4]
    with np.errstate(invalid="ignore", divide="ignore"):
        sigma_depth = np.sqrt(cost / (P - 1) / hessian)
    sigma = SIGMA_SCALE * sigma_depth * np.abs(np.einsum("ni,ni->n", D[:, 4], normal))
    correlation = 1 - cost / (2 * P)
    shift = np.linalg.norm(controls[:, 4] - start, axis=1)
    valid = np.isfinite(cost) & np.all(np.isfinite(X), axis=1) & np.isfinite(sigma)
    X[~valid] = np.nan
    return X, normal, sigma, correlation, shift, valid
