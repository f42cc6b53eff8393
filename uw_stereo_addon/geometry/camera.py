"""Pinhole camera with OpenCV (Brown-Conrady, rational) lens distortion.

Frames and conventions (see docs/conventions.md):

- camera frame: OpenCV, x right, y down, z forward, metres;
- pixels: OpenCV, (0, 0) is the CENTRE of the top-left pixel, x to the right, y down;
- normalised coordinates: (x/z, y/z) of a point in the camera frame, before distortion;
- distortion is applied in the "undistorted -> distorted" direction, exactly as
  ``cv2.projectPoints`` does, with OpenCV's coefficient order
  (k1, k2, p1, p2, k3, k4, k5, k6): radial numerator k1..k3, rational denominator k4..k6.

SYNOPSIS::

    cam = PinholeCamera(K=[[fx, 0, cx], [0, fy, cy], [0, 0, 1]], image_size=(w, h),
                        dist=(k1, k2, p1, p2, k3))
    px = cam.project(points_cam)          # (..., 3) metres -> (..., 2) px
    rays = cam.backproject(px)            # (..., 2) px -> (..., 3) unit rays, camera frame
    und = cam.undistort_points(px)        # exact inverse of the distortion (Newton, 1e-9 and better)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import CameraModelError
from ..io.arrays import check_last_dim

#: Number of distortion coefficients we model (OpenCV's rational model).
N_DIST = 8

#: The most pixels an image (and so a camera's image size) may have: above every stills camera
#: (150 megapixels) and below OpenCV's decoding limit (2**30), so that an absurd size in a rig file or an
#: image header is refused by name instead of failing for memory or inside OpenCV.
MAX_IMAGE_PIXELS = 250_000_000


def _size_text(size) -> str:
    """'W x H px' of an image size, a dimension of many digits shortened (it would fill the screen)."""
    return "x".join(str(v) if v < 10**12 else f"(a {len(str(v))}-digit number)" for v in size) + " px"


def _as_dist8(dist) -> np.ndarray:
    d = np.asarray(dist, dtype=float).ravel()
    if d.size not in (0, 4, 5, 8):
        raise CameraModelError(
            f"dist: expected 0, 4, 5 or 8 OpenCV coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]), "
            f"got {d.size}; thin-prism and tilted-sensor terms are not supported"
        )
    out = np.zeros(N_DIST)
    out[: d.size] = d
    return out


@dataclass(frozen=True, kw_only=True, eq=False)
class PinholeCamera:
    """Intrinsics of one camera: K (px), image size (px) and OpenCV distortion.

    :param K: 3x3 camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] in pixels (OpenCV pixel centres).
    :param image_size: (width, height) in pixels.
    :param dist: OpenCV distortion coefficients, 0, 4, 5 or 8 of them (k1, k2, p1, p2, k3, k4, k5, k6).
    """

    K: np.ndarray
    image_size: tuple[int, int]
    dist: np.ndarray = field(default_factory=lambda: np.zeros(N_DIST))

    def __post_init__(self):
        K = np.array(self.K, dtype=float)
        if K.shape != (3, 3):
            raise CameraModelError(f"K: expected a 3x3 matrix, got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            raise CameraModelError("K: contains NaN or infinite values")
        if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
            raise CameraModelError(f"K: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CameraModelError(f"K: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
        size = tuple(int(v) for v in np.asarray(self.image_size).ravel())
        if len(size) == 2 and min(size) > 0 and size[0] * size[1] > MAX_IMAGE_PIXELS:
            raise CameraModelError(f"image_size: {_size_text(size)} is more than the {MAX_IMAGE_PIXELS // 10**6} "
                                   f"megapixels an image may have; is it the camera's image size in pixels?")
        if len(size) != 2 or min(size) <= 0 or np.any(np.asarray(self.image_size, dtype=float) != size):
            raise CameraModelError(f"image_size: expected (width, height) positive integers, got {self.image_size}")
        dist = _as_dist8(self.dist)
        if not np.all(np.isfinite(dist)):
            raise CameraModelError("dist: contains NaN or infinite values")
        K.setflags(write=False)
        dist.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "image_size", size)
        object.__setattr__(self, "dist", dist)

    # ------------------------------------------------------------------ basic properties
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def skew(self) -> float:
        return float(self.K[0, 1])

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0))

    def equals(self, other: "PinholeCamera") -> bool:
        """Exact equality of every parameter."""
        return (
            isinstance(other, PinholeCamera)
            and np.array_equal(self.K, other.K)
            and self.image_size == other.image_size
            and np.array_equal(self.dist, other.dist)
        )

    def in_image(self, pixels) -> np.ndarray:
        """True where a pixel position (..., 2) lies on the sensor, i.e. within
        [-0.5, w - 0.5] x [-0.5, h - 0.5] (OpenCV pixel centres)."""
        q = check_last_dim(pixels, 2, "pixels")
        w, h = self.image_size
        return (q[..., 0] >= -0.5) & (q[..., 0] <= w - 0.5) & (q[..., 1] >= -0.5) & (q[..., 1] <= h - 0.5)

    # ------------------------------------------------------------------ K
    def normalized_to_pixels(self, xy) -> np.ndarray:
        """Distorted normalised coordinates (..., 2) -> pixels (..., 2)."""
        xy = check_last_dim(xy, 2, "xy")
        K = self.K
        u = K[0, 0] * xy[..., 0] + K[0, 1] * xy[..., 1] + K[0, 2]
        v = K[1, 1] * xy[..., 1] + K[1, 2]
        return np.stack([u, v], axis=-1)

    def pixels_to_normalized(self, pixels) -> np.ndarray:
        """Pixels (..., 2) -> distorted normalised coordinates (..., 2) (inverse of K only)."""
        q = check_last_dim(pixels, 2, "pixels")
        K = self.K
        y = (q[..., 1] - K[1, 2]) / K[1, 1]
        x = (q[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return np.stack([x, y], axis=-1)

    # ------------------------------------------------------------------ distortion
    def _distort_with_jacobian(self, xy: np.ndarray, jacobian: bool):
        k1, k2, p1, p2, k3, k4, k5, k6 = self.dist
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        radial = num / den
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        out = np.stack([xd, yd], axis=-1)
        if not jacobian:
            return out, None
        dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
        dradial = (dnum * den - num * dden) / (den * den)  # d radial / d r2
        J = np.empty(xy.shape + (2,))
        J[..., 0, 0] = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        J[..., 0, 1] = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        J[..., 1, 0] = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        J[..., 1, 1] = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        return out, J

    def distort(self, xy) -> np.ndarray:
        """Undistorted normalised coordinates (..., 2) -> distorted normalised coordinates (..., 2)."""
        xy = check_last_dim(xy, 2, "xy")
        return self._distort_with_jacobian(xy, False)[0]

    def undistort_normalized(self, xy_distorted, *, tol: float = 1e-14, max_iter: int = 50):
        """Exact inverse of :meth:`distort` by vectorised Newton iterations.

        :param xy_distorted: distorted normalised coordinates (..., 2).
        :returns: (xy, ok): undistorted normalised coordinates (..., 2) and a boolean mask (...) that
            is False where the iteration did not converge (outside the region where the distortion
            polynomial is invertible); those entries are NaN.
        """
        target_in = check_last_dim(xy_distorted, 2, "xy_distorted")
        if not self.has_distortion:
            return target_in.copy(), np.all(np.isfinite(target_in), axis=-1)
        target = target_in.reshape(-1, 2)
        xy = target.copy()
        ok = np.zeros(len(target), dtype=bool)
        idx = np.flatnonzero(np.all(np.isfinite(target), axis=-1))
        for _ in range(max_iter):
            if idx.size == 0:
                break
            cur = xy[idx]
            f, J = self._distort_with_jacobian(cur, True)
            res = f - target[idx]
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.stack([J[:, 1, 1] * res[:, 0] - J[:, 0, 1] * res[:, 1],
                                 J[:, 0, 0] * res[:, 1] - J[:, 1, 0] * res[:, 0]], axis=-1) / det[:, None]
            cur = cur - step
            xy[idx] = cur
            size = np.abs(step).max(axis=-1)
            done = size <= tol * (1.0 + np.abs(cur).max(axis=-1))
            bad = ~np.isfinite(size) | (det <= 0)
            ok[idx[done & ~bad]] = True
            idx = idx[~(done | bad)]
        # a small Newton step does not prove we found the root: check the residual
        f = self._distort_with_jacobian(np.where(ok[:, None], xy, 0.0), False)[0]
        ok &= np.all(np.abs(f - target) <= 1e-12 * (1.0 + np.abs(target)), axis=-1)
        xy[~ok] = np.nan
        return xy.reshape(target_in.shape), ok.reshape(target_in.shape[:-1])

    def border_pixels(self, across: int = 64, down: int = 48) -> np.ndarray:
        """Points (2 (across + down), 2) px on the image's outer edge (pixel edges, -0.5 and w - 0.5),
        ``across`` along the top and the bottom, ``down`` along each side, corners included."""
        w, h = self.image_size
        u, v = np.linspace(-0.5, w - 0.5, across), np.linspace(-0.5, h - 0.5, down)
        return np.concatenate([np.stack([u, np.full_like(u, -0.5)], -1), np.stack([u, np.full_like(u, h - 0.5)], -1),
                               np.stack([np.full_like(v, -0.5), v], -1), np.stack([np.full_like(v, w - 0.5), v], -1)])

    @cached_property
    def fov_radius(self) -> float:
        """Largest undistorted normalised radius (tan of the angle off the optical axis) of the
        image border (sampled every ~1/128 of each side, corners included): directions farther out
        cannot be imaged, even where the distortion polynomial folds them back into the image."""
        xy, ok = self.undistort_normalized(self.pixels_to_normalized(self.border_pixels(129, 97)))
        if not ok.all():
            raise CameraModelError(
                "dist: the distortion cannot be inverted at the image border; the coefficients do not "
                "describe a lens for this image size (check them, or their order k1, k2, p1, p2, k3)")
        return float(np.linalg.norm(xy, axis=-1).max())

    def in_view(self, directions) -> np.ndarray:
        """True where camera-frame directions (..., 3) lie in front of the camera and within
        :attr:`fov_radius` (0.1 % margin): where the distortion model is valid."""
        v = check_last_dim(directions, 3, "directions")
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.linalg.norm(v[..., :2], axis=-1) / v[..., 2]
        return (v[..., 2] > 0) & (r <= self.fov_radius * 1.001)

    # ------------------------------------------------------------------ camera-frame maps
    def project(self, points_cam) -> np.ndarray:
        """Points in the camera frame (..., 3) metres -> pixels (..., 2). Points with z <= 0 give NaN."""
        p = check_last_dim(points_cam, 3, "points_cam")
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(p[..., 2] > 0, p[..., 2], np.nan)
            xy = p[..., :2] / z[..., None]
        return self.normalized_to_pixels(self.distort(xy))

    def backproject(self, pixels) -> np.ndarray:
        """Pixels (..., 2) -> unit ray directions (..., 3) in the camera frame (z > 0).
        NaN where the distortion cannot be inverted."""
        xy, _ = self.undistort_normalized(self.pixels_to_normalized(pixels))
        v = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    def undistort_points(self, pixels) -> np.ndarray:
        """Distorted pixels (..., 2) -> the pixels an undistorted camera with the same K would see."""
        xy, _ = self.undistort_normalized(self.pixels_to_normalized(pixels))
        return self.normalized_to_pixels(xy)

    def scaled(self, factor: float) -> "PinholeCamera":
        """The same camera for an image resized by ``factor`` (e.g. 0.2 for 1600x1200 -> 320x240):
        K scaled about the pixel-edge origin, so x' + 0.5 = factor (x + 0.5); distortion unchanged.
        The new size must come out whole."""
        w, h = self.image_size
        size = (w * factor, h * factor)
        if not all(abs(v - round(v)) < 1e-9 for v in size):
            raise CameraModelError(f"scaled: {w}x{h} px times {factor} is not a whole number of pixels")
        S = np.diag([factor, factor, 1.0])
        S[:2, 2] = 0.5 * factor - 0.5
        return PinholeCamera(K=S @ self.K, image_size=tuple(int(round(v)) for v in size), dist=self.dist)

    def pixel_grid(self, step: float = 1.0) -> np.ndarray:
        """Pixel centres (h', w', 2) covering the whole image every ``step`` px, edges included."""
        w, h = self.image_size
        u = np.unique(np.append(np.arange(0.0, w - 1, step), w - 1.0))
        v = np.unique(np.append(np.arange(0.0, h - 1, step), h - 1.0))
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv], axis=-1)
