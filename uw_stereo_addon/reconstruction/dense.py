"""Dense reconstruction of a stereo pair through its housings: semi-global matching (OpenCV SGBM)
on the rectified pair, every match mapped back to its ORIGINAL pixels exactly and triangulated with
the exact refractive rays (so the rectification's residual only costs matches, never accuracy); a
triangle mesh over the matched grid; then (by default) every point refined photometrically in the
ORIGINAL images through the exact projection (:mod:`.refinement`), which removes SGBM's
pixel-locking and gives each point its sigma; binary PLY files.

Frames and units: points in metres in the LEFT camera frame (OpenCV: x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UWStereoError
from ..rectification.correction import Rectification
from .refinement import refine_surface
from .triangulation import triangulate, triangulate_midpoint

#: the largest SGBM block accepted (px): beyond it the block spans whole objects
MAX_BLOCK_PX = 31
#: the point spacing (full-size rectified px) of the first, half-size pass of a range-adaptive reconstruction
ROUGH_STEP_PX = 8
#: the half-size pass's distance range: its points' 1st-99th percentile widened by this fraction
ROUGH_MARGIN = 0.05


class ReconstructionError(UWStereoError, ValueError):
    """A pair that cannot be reconstructed as asked (no overlap, no matches, bad settings)."""


@dataclass(frozen=True)
class DenseSurface:
    """``points`` (N, 3) m (left camera frame), ``faces`` (F, 3) vertex indices, ``grey`` (N,) uint8
    (the left image), ``pixels_left`` (N, 2) ORIGINAL pixels, ``gap_m`` (N,) rays' closest
    approach of the SGBM match, ``disparities`` (min, max) px searched, ``sigma_m`` (N,) each
    point's 1-sigma along the surface normal from the image noise (NaN where it was not refined),
    ``grid`` (rows, columns) the index of the point at every ``step_px``-th rectified pixel (-1: none)."""

    points: np.ndarray
    faces: np.ndarray
    grey: np.ndarray
    pixels_left: np.ndarray
    gap_m: np.ndarray
    disparities: tuple
    sigma_m: np.ndarray
    grid: np.ndarray

    @property
    def refined(self) -> np.ndarray:
        """(N,) True for the points the refinement placed (those with a sigma)."""
        return np.isfinite(self.sigma_m)

    def sigma_median_m(self) -> float | None:
        """The median sigma of the refined points (m), None when none was refined."""
        refined = self.refined
        return float(np.median(self.sigma_m[refined])) if refined.any() else None


def disparity_search(rectification: Rectification, margin_px: float = 8.0,
                     depth_range_m: tuple | None = None) -> tuple[int, int]:
    """(minDisparity, numDisparities) of SGBM for the rectification's distance range (or
    ``depth_range_m`` within it): the disparity f B / z of the virtual pair at the far and near
    ends, widened by ``margin_px`` (the residual)."""
    f = float(rectification.left.K[0, 0])
    near, far = depth_range_m or rectification.depth_range_m
    lo = int(np.floor(f * rectification.baseline_m / far - margin_px))
    hi = f * rectification.baseline_m / near + margin_px
    return lo, int(np.ceil((hi - lo) / 16.0)) * 16


def _grey(image: np.ndarray) -> np.ndarray:
    import cv2

    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.dtype != np.uint8:
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return image


def local_contrast(image: np.ndarray, size_px: int) -> np.ndarray:
    """Standard deviation of the grey values in a ``size_px`` square around each pixel (grey levels):
    where it is near zero there is nothing to match (flat or black areas give arbitrary disparities)."""
    import cv2

    g = image.astype(np.float32)
    mean = cv2.boxFilter(g, -1, (size_px, size_px))
    return np.sqrt(np.maximum(cv2.boxFilter(g * g, -1, (size_px, size_px)) - mean * mean, 0.0))


def grid_faces(index: np.ndarray, depth: np.ndarray, max_jump: float) -> np.ndarray:
    """Two triangles per grid cell whose four corners are points (``index`` >= 0) and whose depths
    (``depth``, same grid) differ by less than ``max_jump`` times their mean (no faces across
    occlusion edges). Returns (F, 3) indices."""
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]
    za, zb, zc, zd = depth[:-1, :-1], depth[:-1, 1:], depth[1:, :-1], depth[1:, 1:]
    quad = np.stack([za, zb, zc, zd])
    ok = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    with np.errstate(invalid="ignore"):  # NaN depths only where a corner is missing, already excluded
        ok &= (quad.max(axis=0) - quad.min(axis=0)) < max_jump * quad.mean(axis=0)
    tris = [np.stack([a[ok], c[ok], b[ok]], -1), np.stack([b[ok], c[ok], d[ok]], -1)]
    return np.concatenate(tris).astype(np.int64)


def _disparities(left: np.ndarray, right: np.ndarray, lo: int, num: int, block_px: int) -> np.ndarray:
    """SGBM's disparities (px, float32; below ``lo`` where none) of rectified grey images, searched
    over ``lo`` .. ``lo + num`` (``num`` a multiple of 16), with a ``block_px`` block."""
    import cv2

    sgbm = cv2.StereoSGBM_create(minDisparity=lo, numDisparities=num, blockSize=block_px, P1=8 * block_px**2,
                                 P2=32 * block_px**2, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
                                 speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    # SGBM leaves the first lo + num columns unmatched: pad both images on the left (the padding
    # matches nothing) and crop the disparities back. Columns left of ``lo`` cannot match (their
    # match would lie left of the right image), so num columns of padding are enough
    pad = max(num + min(lo, 0), 0)
    padded = [cv2.copyMakeBorder(img, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0) for img in (left, right)]
    return (sgbm.compute(*padded).astype(np.float32) / 16.0)[:, pad:]


def rough_range(rectification: Rectification, maps, left_image: np.ndarray, right_image: np.ndarray, *,
                block_px: int = 5, margin: float = ROUGH_MARGIN) -> tuple[float, float] | None:
    """A pair's own distance range (near, far) m, quickly: SGBM on the rectified pair at half
    resolution, every ROUGH_STEP_PX-th pixel triangulated exactly; the 1st to 99th percentile of
    the points' z widened by ``margin`` (a fraction) and kept within the rectification's range
    (all of it where the surface lies outside). None where nothing matched."""
    return _rough_range(rectification, maps.remap("left", _grey(left_image)), maps.remap("right", _grey(right_image)),
                        block_px, margin)


def _rough_range(rectification: Rectification, left: np.ndarray, right: np.ndarray, block_px: int,
                 margin: float) -> tuple[float, float] | None:
    """:func:`rough_range` of the RECTIFIED grey pair ``left``, ``right``."""
    import cv2

    left, right = cv2.pyrDown(left), cv2.pyrDown(right)
    lo, num = disparity_search(rectification)
    half_lo = lo // 2
    disparity = 2 * _disparities(left, right, half_lo, int(np.ceil((num / 2 + 1) / 16)) * 16, block_px)
    step = ROUGH_STEP_PX // 2
    ys, xs = np.mgrid[0:disparity.shape[0]:step, 0:disparity.shape[1]:step]
    d = disparity[ys, xs].ravel()
    ok = d >= 2 * half_lo
    rect_left = np.stack([2.0 * xs.ravel()[ok], 2.0 * ys.ravel()[ok]], -1)  # full size (pyrDown: pixel i is 2i)
    rect_right = rect_left - np.stack([d[ok], np.zeros(ok.sum())], -1)
    # the exact rays' midpoints: the range needs no more (the full triangulation takes 3x longer)
    points, _ = triangulate_midpoint(rectification.rig, rectification.left.to_original(rect_left),
                                     rectification.right.to_original(rect_right))
    near, far = rectification.depth_range_m
    z = points[:, 2]
    with np.errstate(invalid="ignore"):
        z = z[(z > 0.8 * near) & (z < 1.25 * far)]
    if len(z) < 10:
        return None
    lo_z, hi_z = np.percentile(z, [1, 99])
    own = max(near, (1 - margin) * lo_z), min(far, (1 + margin) * hi_z)
    return (float(own[0]), float(own[1])) if own[0] < own[1] else (float(near), float(far))


def reconstruct_pair(rectification: Rectification, maps, left_image: np.ndarray, right_image: np.ndarray, *,
                     step_px: int = 2, block_px: int = 5, max_gap_m: float = 0.002, max_jump: float = 0.05,
                     min_contrast: float = 3.0, refine: bool = True, narrow: bool = False) -> DenseSurface:
    """The dense surface of one ORIGINAL image pair (grey or BGR, the calibrated size).

    ``maps``: the :class:`..rectification.images.StereoMaps` of ``rectification``; ``step_px``: a point
    every so many rectified pixels; ``block_px``: SGBM's block (odd); points whose rays pass farther
    apart than ``max_gap_m`` or that lie outside the rectification's distance range (+-25 %) are
    dropped, and so are points whose patch (2 blocks wide) has a grey-level standard deviation below
    ``min_contrast`` in either image (nothing to match there); ``max_jump``: faces only where
    neighbouring depths differ by less than this fraction; ``refine``: refine every point in the
    original images (:func:`.refinement.refine_surface`; about 0.1-0.2 mm median error at 1-2.5 m
    on the renders, against about 1 mm without, at several times the time); ``narrow``: search
    only the disparities of the pair's own distances, as a half-size pass finds them
    (:func:`rough_range`; the rectification stays as given: a survey's fast path)."""
    if step_px < 1 or block_px < 1 or block_px % 2 == 0:
        raise ReconstructionError(f"step must be >= 1 px and the block an odd number of px, got {step_px}, {block_px}")
    w, h = rectification.left.image_size
    if block_px > MAX_BLOCK_PX or step_px > min(w, h) // 8:
        raise ReconstructionError(f"block {block_px} px and step {step_px} px: the block must be at most "
                                  f"{MAX_BLOCK_PX} px (larger blocks smear the surface into one depth) and the step "
                                  f"at most {min(w, h) // 8} px for these {w}x{h} px rectified images")
    left, right = maps.remap("left", _grey(left_image)), maps.remap("right", _grey(right_image))
    own = _rough_range(rectification, left, right, block_px, ROUGH_MARGIN) if narrow else None
    lo, num = disparity_search(rectification, depth_range_m=own)
    disparity = _disparities(left, right, lo, num, block_px)
    # where the rectified left image shows the original one (black borders are not the scene)
    inside = maps.remap("left", np.full(left_image.shape[:2], 255, np.uint8)) == 255
    h, w = disparity.shape
    ys, xs = np.mgrid[0:h:step_px, 0:w:step_px]
    d = disparity[ys, xs]
    contrast_left, contrast_right = local_contrast(left, 2 * block_px + 1), local_contrast(right, 2 * block_px + 1)
    xr = np.clip(np.round(xs - np.where(np.isfinite(d), d, 0.0)).astype(int), 0, w - 1)
    ok = (d >= lo) & inside[ys, xs] & (contrast_left[ys, xs] >= min_contrast) & (contrast_right[ys, xr] >= min_contrast)
    rect_left = np.stack([xs, ys], -1).astype(float)
    rect_right = rect_left - np.stack([d, np.zeros_like(d)], -1)
    sel = np.flatnonzero(ok.ravel())
    if len(sel) == 0:
        raise ReconstructionError("no matches in this pair: check that both images show the same scene within "
                                  f"the distance range {rectification.depth_range_m[0]:g}-"
                                  f"{rectification.depth_range_m[1]:g} m")
    ql = rectification.left.to_original(rect_left.reshape(-1, 2)[sel])
    qr = rectification.right.to_original(rect_right.reshape(-1, 2)[sel])
    finite = np.all(np.isfinite(ql), axis=1) & np.all(np.isfinite(qr), axis=1)
    sel, ql, qr = sel[finite], ql[finite], qr[finite]
    tri = triangulate(rectification.rig, ql, qr)
    near, far = rectification.depth_range_m
    z = tri.points[:, 2]
    with np.errstate(invalid="ignore"):
        keep = tri.valid & (tri.gap <= max_gap_m) & (z > 0.8 * near) & (z < 1.25 * far)
    sel, ql, X, gap = sel[keep], ql[keep], tri.points[keep], tri.gap[keep]
    if len(sel) == 0:
        raise ReconstructionError("every match failed the checks (ray gap, distance range): widen the range or "
                                  "check the calibration")
    index = np.full(ys.size, -1, np.int64)
    index[sel] = np.arange(len(sel))
    index = index.reshape(ys.shape)
    depth = np.full(ys.size, np.nan)
    depth[sel] = X[:, 2]
    faces = grid_faces(index, depth.reshape(ys.shape), max_jump)
    grey = left[ys.ravel()[sel], xs.ravel()[sel]]
    sigma = np.full(len(X), np.nan)
    if refine:
        X, sigma = refine_surface(rectification.rig, _grey(left_image), _grey(right_image), ql, X, faces, index)
    return DenseSurface(X, faces, grey, ql, gap, (lo, lo + num), sigma, index)


def vertical_residual_px(rectification: Rectification, points: np.ndarray) -> np.ndarray:
    """How far apart the rows of ``points`` (N, 3) m (left frame) lie in the two rectified images
    (px): 0 on exact epipolar rows; the one-pinhole correction leaves some away from its
    reference depth."""
    rig = rectification.rig
    left = rectification.left.from_original(rig.left.project(points).pixels)
    right = rectification.right.from_original(rig.right.project(rig.right_from_left(points)).pixels)
    return np.abs(left[:, 1] - right[:, 1])


def reconstruct_adaptive(rig, left_image: np.ndarray, right_image: np.ndarray, depth_range_m, *,
                         first: tuple | None = None, **settings) -> tuple[DenseSurface, Rectification]:
    """Range-adaptive :func:`reconstruct_pair`: a quick first pass with the rectification for
    ``depth_range_m`` (``first``: its (Rectification, StereoMaps), when already made for a set)
    finds the pair's own distance range (:func:`rough_range`); the pair is rectified again for that
    range, where the virtual pinholes are exact to the pair's own depth spread (thick far ports:
    0.002-0.02 px median vertical residual per pair, against 0.08-0.17 px for 1-3 m), and
    reconstructed (``settings`` as :func:`reconstruct_pair` takes them). The pair's range is its
    1st-99th percentile of depth +-5 %: surface beyond it, in the tails, is matched only within
    SGBM's margin. Returns (surface, the pair's rectification)."""
    from ..rectification.correction import rectify
    from ..rectification.images import StereoMaps

    if first is None:
        whole = rectify(rig, depth_range_m)
        first = (whole, StereoMaps(whole))
    rectification, maps = first
    own = rough_range(rectification, maps, left_image, right_image, block_px=settings.get("block_px", 5))
    if own is None:  # too few points at half size: the whole range, as given
        return reconstruct_pair(rectification, maps, left_image, right_image, **settings), rectification
    own = rectify(rig, own)
    return reconstruct_pair(own, StereoMaps(own), left_image, right_image, **settings), own


def write_surface(path, surface: DenseSurface, *, overwrite: bool = False):
    """``surface`` as a binary PLY mesh (io/ply.py), with the vertices' sigmas where it was refined."""
    from ..io.ply import write_ply

    return write_ply(path, surface.points, surface.grey, surface.faces,
                     sigma=surface.sigma_m if surface.refined.any() else None, overwrite=overwrite)


def reconstruct_files(rig, left_path, right_path, depth_range_m, **settings) -> tuple[DenseSurface, Rectification]:
    """:func:`reconstruct_adaptive` of two ORIGINAL image files of the calibrated ``rig`` (a
    :class:`StereoRig`) for a scene within ``depth_range_m`` (near, far) m; ``settings`` as
    :func:`reconstruct_pair` takes them (``step_px``, ``block_px``, ``max_gap_m``, ...). Raises
    :class:`UWStereoError` where the images are not the calibrated size."""
    from ..imaging.imagesets import load_grey, single_pair

    pair = single_pair(left_path, right_path)
    if tuple(pair.image_size) != tuple(rig.left.image_size):
        raise UWStereoError(f"the images are {pair.image_size[0]}x{pair.image_size[1]} px, the calibration is for "
                            f"{rig.left.image_size[0]}x{rig.left.image_size[1]} px")
    return reconstruct_adaptive(rig, load_grey(left_path), load_grey(right_path), depth_range_m, **settings)
