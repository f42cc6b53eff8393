"""Where a clicked point can be and where it moves to: the exact epipolar curve of a left click in the
right image (through both housings), how far a right click lies from it, checks of a measurement's
clicks, and the refinements (along the curve by template matching, onto a checker corner's saddle).

Pixels: OpenCV pixels of the ORIGINAL images ((0, 0) is the centre of the top-left pixel); depths in
metres along the left camera's z axis.
"""

from __future__ import annotations

import numpy as np

from ..geometry.rig import StereoRig
from ..io.arrays import check_last_dim
from .measures import MeasurementError


def epipolar_curve(rig: StereoRig, left_px, depth_range_m=(0.3, 10.0), samples: int = 128) -> np.ndarray:
    """Right-image pixels (samples, 2) of the points along the left pixel's ray in water from
    ``depth_range_m`` (near, far) m from the left camera, evenly in inverse depth (NaN where the
    right camera cannot image them). Exact: a flat port bends the epipolar line into this curve."""
    q = check_last_dim(left_px, 2, "left_px").reshape(2)
    rays = rig.left.backproject(q)
    if not rays.valid:
        raise MeasurementError(f"left pixel ({q[0]:.1f}, {q[1]:.1f}) has no ray into the water")
    near, far = depth_range_m
    z = 1.0 / np.linspace(1.0 / near, 1.0 / far, samples)
    s = (z - rays.origins[2]) / rays.directions[2]
    X = rays.origins + s[:, None] * rays.directions
    proj = rig.right.project(rig.right_from_left(X))
    return np.where(proj.valid[:, None], proj.pixels, np.nan)


def curve_distance_px(curve: np.ndarray, px) -> float:
    """Distance (px) from ``px`` (2,) to the polyline ``curve`` (M, 2) (NaN vertices skipped)."""
    c = curve[np.all(np.isfinite(curve), axis=1)]
    p = np.asarray(px, dtype=float).reshape(2)
    if len(c) == 0:
        return float("inf")
    if len(c) == 1:
        return float(np.linalg.norm(c[0] - p))
    a, b = c[:-1], c[1:]
    ab = b - a
    t = np.clip(np.einsum("ni,ni->n", p - a, ab) / np.maximum(np.einsum("ni,ni->n", ab, ab), 1e-300), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def check_clicks(rig: StereoRig, left_px, right_px, *, max_curve_px: float = 3.0,
                 depth_range_m=(0.3, 10.0)) -> list[str]:
    """Clicks (N, 2) in both images: a MeasurementError if one lies outside its image; warnings
    (returned) for each right click farther than ``max_curve_px`` from its left click's epipolar
    curve (with the distance: a click on another feature, or a pair from different moments)."""
    ql = check_last_dim(left_px, 2, "left_px").reshape(-1, 2)
    qr = check_last_dim(right_px, 2, "right_px").reshape(-1, 2)
    for side, q, cam in (("left", ql, rig.left), ("right", qr, rig.right)):
        inside = cam.pinhole.in_image(q)
        if not inside.all():
            k = int(np.flatnonzero(~inside)[0])
            w, h = cam.image_size
            raise MeasurementError(f"{side} click {k + 1} at ({q[k, 0]:.1f}, {q[k, 1]:.1f}) px is outside the "
                                   f"{w}x{h} image")
    warnings = []
    if not np.isfinite(max_curve_px):  # only the in-image check was asked for
        return warnings
    for k, (a, b) in enumerate(zip(ql, qr)):
        distance = curve_distance_px(epipolar_curve(rig, a, depth_range_m), b)
        if distance > max_curve_px:
            warnings.append(f"point {k + 1}: the right click is {distance:.1f} px from the epipolar curve of the left "
                            f"click (more than {max_curve_px:g} px): not the same feature?")
    return warnings


def refine_along_curve(left_image: np.ndarray, right_image: np.ndarray, left_px, curve: np.ndarray, right_guess, *,
                       half: int = 10, search_px: float = 30.0) -> tuple[np.ndarray, float]:
    """The right-image match of ``left_px`` on its epipolar ``curve`` (M, 2), near ``right_guess``:
    the patch of (2 half + 1)^2 px around the left point compared (normalised cross-correlation)
    with patches centred on the curve, resampled every 0.25 px within ``search_px`` of the guess
    (``right_guess`` None: along the whole curve inside the image); the peak is interpolated by a
    parabola. Returns (right px (2,), correlation). Grey uint8 or float images (H, W)."""
    import cv2

    c = curve[np.all(np.isfinite(curve), axis=1)]
    if len(c) < 2:
        raise MeasurementError("the epipolar curve of this point is not in the right image")
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    fine = np.arange(0.0, arc[-1], 0.25)
    pts = np.column_stack([np.interp(fine, arc, c[:, 0]), np.interp(fine, arc, c[:, 1])])
    if right_guess is None:
        h, w = right_image.shape[:2]
        pts = pts[(pts[:, 0] >= half) & (pts[:, 1] >= half) & (pts[:, 0] <= w - 1 - half) & (pts[:, 1] <= h - 1 - half)]
        if len(pts) == 0:
            raise MeasurementError("the epipolar curve of this point does not cross the right image")
    else:
        pts = pts[np.linalg.norm(pts - np.asarray(right_guess, float), axis=1) <= search_px]
        if len(pts) == 0:
            raise MeasurementError(f"the right click is more than {search_px:g} px from the epipolar curve")
    size = (2 * half + 1, 2 * half + 1)
    template = cv2.getRectSubPix(np.ascontiguousarray(left_image, np.float32), size,
                                 tuple(float(v) for v in left_px)).ravel()
    template = template - template.mean()
    right = np.ascontiguousarray(right_image, np.float32)
    scores = np.empty(len(pts))
    for k, p in enumerate(pts):  # a few hundred patches along a curve, not pixels of an image
        patch = cv2.getRectSubPix(right, size, (float(p[0]), float(p[1]))).ravel()
        patch = patch - patch.mean()
        scores[k] = float(template @ patch) / max(np.linalg.norm(template) * np.linalg.norm(patch), 1e-12)
    best = int(np.argmax(scores))
    if 0 < best < len(pts) - 1:  # the parabola through the peak and its neighbours: below the 0.25 px step
        before, peak, after = scores[best - 1:best + 2]
        denom = before - 2 * peak + after
        shift = 0.5 * (before - after) / denom if denom < 0 else 0.0
        neighbour = pts[best + 1] if shift > 0 else pts[best - 1]
        return pts[best] + abs(shift) * (neighbour - pts[best]), float(scores[best])
    return pts[best], float(scores[best])


def refine_saddle(image: np.ndarray, px, *, half: int = 4, blur_px: float = 1.5, iterations: int = 10) -> np.ndarray:
    """The X-corner (saddle point) of a checker target near ``px`` (2,), px: the stationary point of
    a quadratic surface fitted (least squares) to the (2 half + 1)^2 patch of the image smoothed by a
    Gaussian of ``blur_px``, re-centred until it moves less than 1e-3 px. On the renders it lands
    0.016-0.022 px (RMS) from the exact projection, cv2.cornerSubPix 0.05-0.07 px. Raises
    MeasurementError when ``px`` is not inside the image or there is no saddle within the patch
    (not a checker corner), or the fit does not settle."""
    import cv2

    px = np.asarray(px, dtype=float)
    h, w = image.shape[:2]
    if not (np.all(np.isfinite(px)) and 0 <= px[0] <= w - 1 and 0 <= px[1] <= h - 1):
        raise MeasurementError(f"({px[0]:.1f}, {px[1]:.1f}) px is not inside the {w}x{h} image")
    smooth = cv2.GaussianBlur(np.ascontiguousarray(image, np.float32), (0, 0), blur_px)
    g = np.arange(-half, half + 1, dtype=float)
    gx, gy = (v.ravel() for v in np.meshgrid(g, g))
    A = np.column_stack([gx * gx, gx * gy, gy * gy, gx, gy, np.ones_like(gx)])
    q = px.copy()
    for _ in range(iterations):
        patch = cv2.getRectSubPix(smooth, (2 * half + 1, 2 * half + 1), (float(q[0]), float(q[1])))
        a, b, c, d, e, _ = np.linalg.lstsq(A, patch.ravel().astype(float), rcond=None)[0]
        H = np.array([[2 * a, b], [b, 2 * c]])
        if np.linalg.det(H) >= 0:  # a maximum or minimum, or flat: no saddle here
            raise MeasurementError(f"no checker corner near ({px[0]:.1f}, {px[1]:.1f}) px")
        step = np.linalg.solve(H, [-d, -e])
        q = q + step
        if np.linalg.norm(q - px) > half:
            raise MeasurementError(f"no checker corner within {half} px of ({px[0]:.1f}, {px[1]:.1f}) px")
        if np.linalg.norm(step) < 1e-3:
            return q
    raise MeasurementError(f"the corner near ({px[0]:.1f}, {px[1]:.1f}) px does not settle (blurred or not a "
                           f"checker corner)")



def nearest_saddle(image: np.ndarray, px, *, radius: int = 8, blur_px: float = 1.5) -> np.ndarray:
    """The checker corner nearest ``px`` (2,) within ``radius`` px, for a point that may lie farther
    from it than :func:`refine_saddle` reaches (a detector's keypoint): the strongest saddle
    (the most negative Hessian determinant of the image smoothed by ``blur_px``) in the window,
    then refined by refine_saddle. Raises MeasurementError as refine_saddle does."""
    import cv2

    px = np.asarray(px, dtype=float)
    h, w = image.shape[:2]
    if not (np.all(np.isfinite(px)) and 0 <= px[0] <= w - 1 and 0 <= px[1] <= h - 1):
        raise MeasurementError(f"({px[0]:.1f}, {px[1]:.1f}) px is not inside the {w}x{h} image")
    margin = radius + 3  # the derivatives' support, cut off again below
    smooth = cv2.GaussianBlur(np.ascontiguousarray(image, np.float32), (0, 0), blur_px)
    patch = cv2.getRectSubPix(smooth, (2 * margin + 1, 2 * margin + 1), (float(px[0]), float(px[1])))
    det = (cv2.Sobel(patch, cv2.CV_32F, 2, 0) * cv2.Sobel(patch, cv2.CV_32F, 0, 2)
           - cv2.Sobel(patch, cv2.CV_32F, 1, 1) ** 2)
    g = np.arange(-margin, margin + 1)
    det[np.hypot(*np.meshgrid(g, g)) > radius] = np.inf
    row, col = np.unravel_index(int(np.argmin(det)), det.shape)
    if not det[row, col] < 0:
        raise MeasurementError(f"no checker corner within {radius} px of ({px[0]:.1f}, {px[1]:.1f}) px")
    return refine_saddle(image, px + [g[col], g[row]])
