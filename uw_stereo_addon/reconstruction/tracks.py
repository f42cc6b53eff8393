"""Photometric refinement of a multi-pair model's observations: every image point of a scene point
moved to where that image shows the same patch of surface as the point's reference view does.

COLMAP's SIFT keypoints are each detected on its own image, a few tenths of a pixel from where the
same scene point lies in the other images (more in far, tilted views), and the pair poses of a model
carry that noise. Here each scene point keeps one reference observation (in the view that sees it
largest: the nearest camera); a small plane patch around it (the plane through the point with the
model's local normal) is seen by the reference image on its own pixel grid and projected exactly,
through the housings and the pair's pose, into every other image that sees the point; each such
observation is shifted (2 px parameters) until its patch agrees with the reference patch (least
squares on zero-mean, unit-variance intensities: normalised cross-correlation). The exact
adjustment (adjustment.adjust) then refines poses and points against the refined pixels.

As in the dense refinement, the exact projection is evaluated at a patch's 3x3 control points only;
the other patch pixels are their biquadratic interpolation (refinement._patch).

Frames and units: poses ``left_from_reference`` (4x4), points in metres in the reference frame;
pixels in the ORIGINAL images (OpenCV convention).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..geometry.rig import StereoRig
from ..imaging.sampling import sample_bilinear
from .adjustment import Observations, _project
from .refinement import _normalised, _patch

#: the patch: (2 HALF_PX + 1)^2 reference pixels
HALF_PX = 7
#: model points whose plane is fitted to find a point's normal
NORMAL_NEIGHBOURS = 12
#: a refined observation that moved farther than this (px) from where the model put it found another
#: patch: it is left out
MAX_SHIFT_PX = 1.5
#: a refined observation whose patch correlates less than this with the reference patch is left out
MIN_CORRELATION = 0.8
#: Gauss-Newton steps of each shift
ITERATIONS = 10


def _normals(points: np.ndarray) -> np.ndarray:
    """Each point's unit normal (N, 3): the direction of least spread of its NORMAL_NEIGHBOURS nearest
    model points (NaN where there are too few points)."""
    from scipy.spatial import cKDTree

    k = min(NORMAL_NEIGHBOURS, len(points))
    if k < 3:
        return np.full_like(points, np.nan)
    _, idx = cKDTree(points).query(points, k=k)
    near = points[idx] - points[idx].mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", near, near))
    return vectors[:, :, 0]


def _in_pair(poses: np.ndarray, pair: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Reference-frame points ``X`` (M, K, 3) in the left camera frames of ``pair`` (M,)."""
    return np.einsum("mij,mkj->mki", poses[pair, :3, :3], X) + poses[pair, None, :3, 3]


def _fit_shifts(image: np.ndarray, gradient, template: np.ndarray, positions: np.ndarray):
    """Gauss-Newton with step halving on a 2-D shift per patch: the normalised ``template`` (M, P)
    against ``image`` sampled at ``positions`` (M, P, 2) + the shift (``gradient``: its d/dx and
    d/dy images). Returns (shifts (M, 2) px,
    correlations (M,); NaN where the patch left the image or had no texture)."""
    M, P = template.shape
    shift = np.zeros((M, 2))

    def evaluate(s):
        pos = positions + s[:, None, :]
        b, std = _normalised(sample_bilinear(image, pos.reshape(-1, 2)).reshape(M, P))
        g = np.stack([sample_bilinear(c, pos.reshape(-1, 2)).reshape(M, P) for c in gradient], axis=-1)
        return template - b, b, std, g

    r, b, std, g = evaluate(shift)
    cost = np.sum(r * r, axis=1)
    length = np.ones(M)
    for _ in range(ITERATIONS):
        J = g - g.mean(axis=1, keepdims=True)
        J = -(J - b[..., None] * np.mean(b[..., None] * J, axis=1, keepdims=True)) / std[:, None, None]
        H = np.einsum("mpi,mpj->mij", J, J)
        rhs = np.einsum("mpi,mp->mi", J, r)
        with np.errstate(invalid="ignore", divide="ignore"):
            ok = np.isfinite(cost) & (np.abs(np.linalg.det(H)) > 1e-12)
            step = np.zeros((M, 2))
            step[ok] = -np.linalg.solve(H[ok], rhs[ok][..., None])[..., 0] * length[ok, None]
        r_t, b_t, std_t, g_t = evaluate(shift + step)
        cost_t = np.sum(r_t * r_t, axis=1)
        with np.errstate(invalid="ignore"):
            better = ok & (cost_t < cost)
        shift[better] += step[better]
        cost[better], r[better], b[better], std[better], g[better] = (cost_t[better], r_t[better], b_t[better],
                                                                      std_t[better], g_t[better])
        length = np.where(better, 1.0, length / 2)
    return shift, 1 - cost / (2 * P)


def _by_image(obs: Observations) -> dict:
    """{(pair, right): the indices of the observations in that image} (in observation order)."""
    image_of = 2 * obs.pair + obs.right
    order = np.argsort(image_of, kind="stable")
    cuts = np.flatnonzero(np.diff(image_of[order])) + 1
    return {(int(image_of[m[0]]) // 2, bool(image_of[m[0]] % 2)): m for m in np.split(order, cuts) if len(m)}


def shared_pixel_factors(obs: Observations, pairs: int) -> np.ndarray:
    """How much larger the refined observations' errors weigh than independent ones would, per pair
    (``pairs``,): patches of nearby observations in an image share pixels (image noise, aliasing, the
    texture itself), so their errors are correlated. A pair's factor (>= 1) for its pose's 1-sigma
    is the square root of the mean over its observations of 1 + the sum of their patches' overlaps
    (fractions of the patch area) with the others in the same image: the variance of a mean of
    equally correlated errors (1 for a pair without observations)."""
    from scipy.spatial import cKDTree

    width = 2 * HALF_PX + 1
    inflation = np.ones(len(obs.pair))
    for members in _by_image(obs).values():
        near = cKDTree(obs.pixels[members]).query_pairs(width, p=np.inf, output_type="ndarray")
        if not len(near):
            continue
        d = np.abs(obs.pixels[members[near[:, 0]]] - obs.pixels[members[near[:, 1]]])
        overlap = (1 - d[:, 0] / width) * (1 - d[:, 1] / width)
        inflation[members] += (np.bincount(near[:, 0], overlap, len(members))
                               + np.bincount(near[:, 1], overlap, len(members)))
    total = np.bincount(obs.pair, inflation, minlength=pairs)
    count = np.bincount(obs.pair, minlength=pairs)
    return np.sqrt(np.where(count > 0, total / np.maximum(count, 1), 1.0))


def refine_observations(rig: StereoRig, obs: Observations, poses: np.ndarray, points: np.ndarray, image) -> tuple:
    """The observations of a model (``poses`` (P, 4, 4) left_from_reference, ``points`` (N, 3) m in
    the reference frame) moved onto their reference views' patches; ``image(pair, right)`` gives the
    ORIGINAL grey image of a pair's camera (asked for at most twice: for the reference patches in
    it, then for the observations in it; none is kept longer). Returns (the refined Observations,
    those left out because their patch was not found (M,) bool): a point keeps its reference
    observation as it was."""
    offsets, W, nodes = _patch(HALF_PX)
    M, N = len(obs.pair), len(points)
    normals = _normals(points)
    # each point's reference observation: the one nearest its camera
    X_cam = _in_pair(poses, obs.pair, points[obs.point][:, None])[:, 0]
    X_cam = np.where(obs.right[:, None], rig.right_from_left(X_cam), X_cam)
    order = np.lexsort((np.linalg.norm(X_cam, axis=1), obs.point))
    first = np.ones(M, bool)
    first[1:] = obs.point[order][1:] != obs.point[order][:-1]
    reference = np.full(N, -1)
    reference[obs.point[order][first]] = order[first]
    is_reference = np.zeros(M, bool)
    is_reference[reference[reference >= 0]] = True
    # the reference patches' control points on each point's plane (reference frame) and their intensities
    corners = np.full((N, 9, 3), np.nan)
    template = np.full((N, len(offsets)), np.nan, np.float32)
    pixels = obs.pixels.copy()
    left_out = np.zeros(M, bool)
    groups = _by_image(obs)
    for key, members in groups.items():
        refs = members[is_reference[members]]
        if len(refs):
            grey = np.asarray(image(*key), np.float32)
            j = obs.point[refs]
            camera = rig.right if key[1] else rig.left
            rays = camera.backproject(obs.pixels[refs][:, None, :] + nodes[None])
            O, D = rays.origins, rays.directions
            if key[1]:  # into the left frame of the pair
                O, D = rig.left_from_right(O), D @ rig.R
            inv = np.linalg.inv(poses[key[0]])
            O, D = O @ inv[:3, :3].T + inv[:3, 3], D @ inv[:3, :3].T
            n = normals[j]
            n = np.where(np.isfinite(n).all(axis=1)[:, None], n, -D[:, 4])
            with np.errstate(invalid="ignore", divide="ignore"):
                depth = np.einsum("ni,nci->nc", n, points[j][:, None] - O) / np.einsum("ni,nci->nc", n, D)
            corners[j] = O + depth[..., None] * D
            template[j], _ = _normalised(sample_bilinear(grey, (obs.pixels[refs][:, None] + offsets[None])
                                                         .reshape(-1, 2)).reshape(len(refs), -1))
    for key, members in groups.items():
        others = members[~is_reference[members]]
        if not len(others):
            continue
        grey = np.asarray(image(*key), np.float32)
        gradient = np.gradient(grey)[::-1]  # d/dx, d/dy
        j = obs.point[others]
        X = _in_pair(poses, obs.pair[others], corners[j]).reshape(-1, 3)
        control = _project(rig, X, np.full(len(X), key[1])).reshape(len(others), 9, 2)
        positions = np.matmul(W, control)
        shift, correlation = _fit_shifts(grey, gradient, template[j], positions)
        found = (np.isfinite(correlation) & (correlation >= MIN_CORRELATION)
                 & (np.linalg.norm(positions[:, len(offsets) // 2] + shift - obs.pixels[others], axis=1)
                    <= MAX_SHIFT_PX))
        pixels[others] = positions[:, len(offsets) // 2] + shift
        left_out[others] = ~found
    return replace(obs, pixels=pixels), left_out
