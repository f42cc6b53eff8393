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

A plane patch cannot follow a tip: across a cone's apex it settles below it (1 mm at 1.3 m with
9 px patches on 1600x1200). Where the refined surface bends within a patch (:func:`bends`), a few
passes with patches that follow the surface itself (:func:`follow_surface`: the grid's own nodes,
interpolated, projected exactly) bring tips and edges to what both images show (cone and dome
tops within 0.13 mm in the median at 1.2-1.5 m: benchmarks/reconstruction.py).

Frames and units: points in metres in the LEFT camera frame (OpenCV); pixels are ORIGINAL pixels.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import repeat

import numpy as np

from ..errors import ShapeError
from ..geometry.rig import StereoRig
from ..imaging.sampling import sample_bilinear
from ..io.arrays import check_last_dim

#: the forward-difference step of the depth along the ray (m per m of depth): ~0.001 px of disparity
DEPTH_STEP = 1e-5
#: a point is settled once a step moves its right match by less than this (px)
SETTLED_PX = 5e-3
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
#: a point's patch bends where its inner and outer grid neighbours' heights differ by more than this
#: many of the surface's median sigma (:func:`bends`): there the surface-following passes
#: (:func:`follow_surface`) refine it. Set on the 1600x1200 specimen plates (3 left most cone
#: tops 1 mm low: a tip's own sigma is large, its plane patch misfits), about 10 % of their points
BEND_SIGMAS = 1.5
#: the surface-following patch: (2 FOLLOW_REACH + 1)^2 grid nodes (5x5 at 2 px: 9x9 px, as the plane's)
FOLLOW_REACH = 2
#: surface-following passes, and the Gauss-Newton steps of each (a pass need not converge: the next goes on)
TIP_PASSES = 5
FOLLOW_ITERATIONS = 2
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
                   faces: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A dense mesh's vertices ``points`` (N, 3) m (left frame; seen at ORIGINAL left pixels
    ``left_px``, with triangles ``faces``, at the nodes of ``grid``: see :func:`grid_neighbours`)
    refined: (points (N, 3), sigma_m (N,) along the normals). First every point by
    :func:`refine_points` with the mesh's smoothed normals (a point whose fit failed or jumped
    farther than MAX_SHIFT_PX keeps its place and has sigma NaN); then where the surface
    :func:`bends` within a patch (tips, edges), those points by :func:`follow_surface`."""
    normals = vertex_normals(points, faces, rings=NORMAL_RINGS)
    fit = refine_points(rig, left_image, right_image, left_px, points, normals)
    good = fit.valid & (fit.shift_px <= MAX_SHIFT_PX)
    X, sigma = np.where(good[:, None], fit.points, points), np.where(good, fit.sigma_m, np.nan)
    which = np.flatnonzero(bends(grid, X, fit.normals, sigma))
    X, depth_sigma = follow_surface(rig, left_image, right_image, left_px, X, grid, which)
    followed = np.isfinite(depth_sigma)
    rays = rig.left.backproject(np.asarray(left_px, float)[followed])
    sigma[followed] = depth_sigma[followed] * np.abs(np.einsum("ni,ni->n", rays.directions, fit.normals[followed]))
    return X, sigma


def refine_points(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, left_px, points, normals=None, *,
                  half_px: int = HALF_PX, iterations: int = 5) -> Refinement:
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


def _grid_patch(reach: int) -> tuple[np.ndarray, np.ndarray]:
    """The node offsets (K, 2) (row, column) of a (2 reach + 1)^2 grid neighbourhood (row-major)
    and the bilinear weights (S, K) of its S = (4 reach + 1)^2 samples at half-node steps (row-major;
    sample S // 2 is the centre node)."""
    n = np.arange(-reach, reach + 1)
    nodes = np.stack(np.meshgrid(n, n, indexing="ij"), -1).reshape(-1, 2)
    t = np.arange(-2 * reach, 2 * reach + 1) / 2
    samples = np.stack(np.meshgrid(t, t, indexing="ij"), -1).reshape(-1, 2)
    hat = np.maximum(0.0, 1.0 - np.abs(samples[:, None, :] - nodes[None, :, :]))  # (S, K, 2)
    return nodes, hat[..., 0] * hat[..., 1]


def grid_neighbours(grid: np.ndarray, which: np.ndarray, reach: int) -> np.ndarray:
    """(M, K) the indices of the (2 reach + 1)^2 grid neighbours (row-major, as :func:`_grid_patch`;
    -1 where there is none) of the points ``which`` (M,), from ``grid`` (rows, columns): the index
    of the point at each node (-1: none)."""
    rows, cols = np.nonzero(grid >= 0)
    node_of = np.zeros((int(grid.max()) + 1 if grid.size else 0, 2), np.int64)
    node_of[grid[rows, cols]] = np.stack([rows, cols], -1)
    nodes, _ = _grid_patch(reach)
    at = node_of[which][:, None, :] + nodes[None]
    inside = np.all((at >= 0) & (at < np.array(grid.shape)), axis=-1)
    at = np.minimum(np.maximum(at, 0), np.array(grid.shape) - 1)
    return np.where(inside, grid[at[..., 0], at[..., 1]], -1)


def bends(grid: np.ndarray, points: np.ndarray, normals: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """(N,) True where the surface bends within a point's patch more than its noise explains: the
    mean height (along the point's normal) of its inner 3x3 grid neighbours above that of the
    outer ring of its 5x5 differs by more than BEND_SIGMAS times the median of the points' ``sigma``
    (m; not the point's own: a plane patch across a tip misfits, so its sigma grows there): 0 on any
    plane, whatever the normal's error. ``grid`` as :func:`grid_neighbours` takes it; points
    without a whole 5x5 neighbourhood do not bend."""
    import cv2

    def box(values, size):  # sums over size x size nodes, per channel, on the grid
        return cv2.boxFilter(values, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)

    at = grid >= 0
    on_grid = np.zeros(grid.shape + (4,), np.float64)
    on_grid[at, :3] = points[grid[at]]
    on_grid[at, 3] = 1.0
    inner, whole = box(on_grid, 3), box(on_grid, 5)
    complete = whole[..., 3] == 25
    difference = np.full(len(points), np.nan)
    index = grid[at & complete]
    mean_inner = inner[at & complete, :3] / 9
    mean_outer = (whole[at & complete, :3] - inner[at & complete, :3]) / 16
    difference[index] = np.einsum("ni,ni->n", mean_inner - mean_outer, normals[index])
    if not np.isfinite(sigma).any():  # nothing refined: no noise level to compare with
        return np.zeros(len(points), bool)
    with np.errstate(invalid="ignore"):
        return np.abs(difference) > BEND_SIGMAS * np.nanmedian(sigma)


def follow_surface(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, left_px, points: np.ndarray,
                   grid: np.ndarray, which, *, passes: int = TIP_PASSES) -> tuple:
    """Refine points ``which`` (indices) of a dense grid with patches that follow the surface itself,
    not a plane: (points (N, 3) m, depth sigmas (N,) m along the left rays: NaN for points not refined).

    ``left_px`` (N, 2) the points' ORIGINAL left pixels, ``points`` (N, 3) m (left frame), at the
    nodes of ``grid`` (:func:`grid_neighbours`); points without a whole (2 FOLLOW_REACH + 1)^2
    neighbourhood are left. The surface is the bilinear interpolation of the grid's nodes; a
    point's patch is its neighbourhood sampled at half-node steps, seen in the left image at its
    interpolated pixels and in the right one at the interpolated exact right pixels of the nodes.
    Each pass gives each point the depth shift along its left ray that makes its patch agree best
    (:func:`_fit_depths`), moves it by the mean shift of its 3x3 nodes (points outside ``which``
    count as unmoved: the mean keeps the grid's finest ripple, which no patch sees, from growing
    pass by pass) and projects the nodes again. Where a plane patch cuts across a tip or an edge
    (a cone's apex: 1 mm low with 9 px patches at 1.3 m), the passes bring the surface to what both
    images show, to the grid's resolution. A point whose last pass moved its right match by less
    than SETTLED_PX takes no further pass."""
    import cv2

    q = check_last_dim(left_px, 2, "left_px").reshape(-1, 2).astype(float)
    X = check_last_dim(points, 3, "points").reshape(-1, 3).astype(float)
    which = np.asarray(which, np.int64).reshape(-1)
    near = grid_neighbours(grid, which, FOLLOW_REACH)
    whole = np.all(near >= 0, axis=1)
    which, near = which[whole], near[whole]
    sigma = np.full(len(X), np.nan)
    if len(which) == 0:
        return X, sigma
    nodes, W = _grid_patch(FOLLOW_REACH)
    central = np.all(np.abs(nodes) <= 1, axis=1)
    L, R = (np.asarray(image, np.float32) for image in (left_image, right_image))
    gradient = np.ascontiguousarray(np.stack(np.gradient(R)[::-1], -1))
    refined = which
    seen = np.unique(near)  # the nodes the patches use: only their rays are needed
    O, D = np.full_like(X, np.nan), np.full_like(X, np.nan)
    rays = rig.left.backproject(q[seen])
    O[seen], D[seen] = rays.origins, rays.directions
    lam = np.einsum("ni,ni->n", X - O, D)

    def right_px(depth, seen):
        """The right pixels (N, 2) of the points ``seen`` at these depths along their left rays (NaN: unseen)."""
        px = np.full((len(X), 2), np.nan)
        out = rig.right.project(rig.right_from_left(O[seen] + depth[seen, None] * D[seen]))
        px[seen] = np.where(out.valid[:, None], out.pixels, np.nan)
        return px

    threads = min(max(cv2.getNumThreads(), 1), MAX_THREADS)
    size = min(BLOCK, -(-len(which) // threads))  # the points shared evenly between the threads

    def block(i, px, motion):
        nb = near[i:i + size]
        base, moves = np.matmul(W, px[nb]), np.matmul(W, motion[nb]).astype(np.float32)
        left = _normalised(_sampled(L, np.matmul(W, q[nb])))[0]
        return _fit_depths(left, R, gradient, lambda idx, shift: base[idx] + shift[:, None, None] * moves[idx],
                           moves, np.zeros(len(nb)), FOLLOW_ITERATIONS)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        for _ in range(passes):
            seen = np.unique(near)
            px = right_px(lam, seen)
            h = DEPTH_STEP * lam
            motion = (right_px(lam + h, seen) - px) / h[:, None]
            starts = range(0, len(which), size)
            shift, cost, hessian, moved_px = (np.concatenate(f) for f in zip(*pool.map(
                block, starts, repeat(px, len(starts)), repeat(motion, len(starts)))))
            good = np.isfinite(cost) & np.isfinite(shift) & (moved_px <= MAX_SHIFT_PX)
            field = np.zeros(len(X))
            field[which[good]] = shift[good]
            step = np.where(good, field[near[:, central]].mean(axis=1), 0.0)
            lam[which] += step
            sigma[which] = np.where(good, _sigma(cost, hessian, len(W)), np.nan)
            # a point that moved its right match by less than SETTLED_PX is done
            going = np.abs(step) * np.linalg.norm(motion[which], axis=1) >= SETTLED_PX
            which, near = which[going], near[going]
            if len(which) == 0:
                break
            size = min(BLOCK, -(-len(which) // threads))
    X[refined] = O[refined] + lam[refined, None] * D[refined]
    return X, sigma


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

    def positions(idx, depth):
        """The right pixels (M, P, 2) of the patches of points ``idx`` at ``depth`` along their centre rays."""
        X = O[idx] + (base[idx] + depth[:, None] * slope[idx])[..., None] * D[idx]
        seen = rig.right.project(rig.right_from_left(X))  # (M, 9): none where the right camera cannot see it
        return np.matmul(W, np.where(seen.valid[..., None], seen.pixels, np.nan))

    # how each patch pixel moves in the right image per metre of depth, at the start: a step moves
    # it by a fraction of a pixel, over which this motion changes by far less than the fit needs
    everyone = np.arange(len(q))
    h = DEPTH_STEP * lam
    start = positions(everyone, lam)
    motion = ((positions(everyone, lam + h) - start) / h[:, None, None]).astype(np.float32)
    lam, cost, hessian, shift = _fit_depths(a, right, gradient, positions, motion, lam, iterations, start)
    X = O[:, 4] + lam[:, None] * D[:, 4]
    sigma = _sigma(cost, hessian, len(offsets)) * np.abs(np.einsum("ni,ni->n", D[:, 4], normal))
    correlation = 1 - cost / (2 * len(offsets))
    valid = np.isfinite(cost) & np.all(np.isfinite(X), axis=1) & np.isfinite(sigma)
    X[~valid] = np.nan
    return X, normal, sigma, correlation, shift, valid


def _sigma(cost, hessian, P):
    """The depth's 1-sigma (m) of fits with these costs and Gauss-Newton Hessians over P pixels."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return SIGMA_SCALE * np.sqrt(cost / (P - 1) / hessian)


def _fit_depths(a, right, gradient, positions, motion, lam, iterations, start=None):
    """Gauss-Newton with step halving on each patch's depth ``lam`` (n,) m: the normalised left
    patches ``a`` (n, P) against the right image sampled at ``positions(idx, depth)`` -> (M, P, 2)
    right pixels (NaN: unseen; ``start``: those at ``lam``, where known), which move by ``motion``
    (n, P, 2) px per metre of depth. Returns
    (depths, costs (sum of squared residuals; NaN: no fit), Gauss-Newton Hessians, how far each
    patch's centre pixel (index P // 2) moved in the right image (px))."""
    n, P = a.shape

    def evaluate(idx, depth, pos=None):
        """Residuals (M, P), the normalised right patch, its std, the right gradients (M, P, 2) and
        the right pixels (M, P, 2)."""
        pos = positions(idx, depth) if pos is None else pos
        b, std = _normalised(_sampled(right, pos))
        return a[idx] - b, b, std, _gradient_at(gradient, pos), pos

    lam = lam.copy()
    r, b, std, grad, pos = evaluate(np.arange(n), lam, start)
    start = pos[:, P // 2].copy()
    cost = np.sum(r**2, axis=1)
    shrink = np.ones(n)  # a refused step is tried again at half the length, then a quarter: then settled
    hessian = np.full(n, np.nan)
    active = np.flatnonzero(np.isfinite(cost))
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
        r_t, b_t, std_t, grad_t, pos_t = evaluate(active, d + step)
        cost_t = np.sum(r_t**2, axis=1)
        with np.errstate(invalid="ignore"):
            better = ok & np.isfinite(cost_t) & (cost_t < cost[active])
        # settled: the step (taken or not) would move the right match by less than SETTLED_PX, or
        # a third shorter try failed too (the images' interpolation, not the model, is what is left)
        settled = ((np.abs(step) * np.linalg.norm(dpos[:, P // 2], axis=1) < SETTLED_PX)
                   | (~better & (shrink[active] <= 0.25)))
        moved = active[better]
        lam[moved], cost[moved] = d[better] + step[better], cost_t[better]
        r[moved], b[moved], std[moved], grad[moved], pos[moved] = (r_t[better], b_t[better], std_t[better],
                                                                   grad_t[better], pos_t[better])
        shrink[active] = np.where(better, 1.0, shrink[active] / 2)
        active = active[~settled]
    return lam, cost, hessian, np.linalg.norm(pos[:, P // 2] - start, axis=1)
