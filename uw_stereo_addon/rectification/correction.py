"""Underwater images -> virtual in-air pinhole images, stereo rectification, and the exact inverse.

A flat port is not a single-viewpoint camera, so no pinhole image is exactly what the housing saw:
the virtual pinhole (centre ``C``, intrinsics ``K``, the real camera's orientation) is made exact for
the points on ONE surface, the plane z = ``reference_depth_m`` of the real camera's frame (the
reference-distance correction of [1], docs/references.md). A virtual pixel maps to the original
pixel by: its ray from ``C`` meets that plane at X; X is projected exactly through the housing. The inverse (original
pixel -> virtual pixel) follows the pixel's ray in water to the same plane, so the two maps are
exact inverses of each other (to rounding), whatever the object distance. Points at another
distance land a little off their reference position; :func:`residual_map` measures how far.

Virtual centre (``centre``):
- ``"camera"``: the real camera's centre (the correction of [1], docs/references.md);
- ``"best-fit"``: the point closest (least squares) to the rays in water of a grid of pixels, the
  Pinax-style virtual viewpoint; far smaller residuals for ports far from the lens.

Virtual intrinsics: square pixels like the original's, the same image size, no distortion, and the
original's pixel scale and position at its principal point (so the corrected image looks like the
original one without refraction and distortion).

Rectification (:func:`rectify`) rotates both virtual cameras (``cv2.stereoRectify`` on the virtual
pair) and composes correction and rectification into ONE map per camera, so an image is
interpolated once. Frames: every camera's own OpenCV frame (x right, y down, z forward), metres;
pixels are OpenCV pixels ((0, 0) is the centre of the top-left pixel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UWStereoError
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig
from ..io.arrays import check_last_dim

CENTRES = ("best-fit", "camera")

#: Grid spacing (px) of the exactly computed map nodes that are interpolated (bicubic) to full size.
MAP_GRID_PX = 16


class CorrectionError(UWStereoError, ValueError):
    """A correction that cannot be built: bad distance range, image size, rig."""


def check_depth_range(depth_range_m, camera: RefractiveCamera | None = None) -> tuple[float, float]:
    """(near, far) m, finite, 0 < near < far, and beyond the port's outer surface."""
    try:
        near, far = (float(v) for v in depth_range_m)
    except (TypeError, ValueError):
        raise CorrectionError(f"distance range: expected two numbers (near, far) in m, got {depth_range_m!r}") from None
    if not (np.isfinite(near) and np.isfinite(far)) or not 0 < near < far:
        raise CorrectionError(f"distance range: expected 0 < near < far (m), got near {near:g}, far {far:g}")
    if camera is not None and camera.port is not None:
        outer = camera.water_depth_m
        if near <= outer:
            raise CorrectionError(f"distance range: near {near:g} m is not in the water, the port's outer surface "
                                  f"is {outer:g} m from the lens")
    return near, far


def reference_depth(depth_range_m) -> float:
    """The depth where the correction is made exact: the middle of the range in inverse depth, which
    balances the residuals at the two ends (they grow with |1/z - 1/z_ref|)."""
    near, far = depth_range_m
    return 2.0 / (1.0 / near + 1.0 / far)


@dataclass(frozen=True, eq=False)
class ViewMap:
    """Exact maps between the ORIGINAL pixels of ``camera`` and the pixels of an output (corrected or
    rectified) pinhole view: centre ``centre_m`` (3,) in the camera frame, rotation ``R`` (3, 3) from
    the camera frame to the output frame, intrinsics ``K`` (3, 3), ``image_size`` (w, h), exact on
    the plane z = ``reference_depth_m`` of the camera frame."""

    camera: RefractiveCamera
    centre_m: np.ndarray
    R: np.ndarray
    K: np.ndarray
    image_size: tuple
    reference_depth_m: float

    def rays(self, pixels) -> tuple[np.ndarray, np.ndarray]:
        """Output pixels (..., 2) -> (origins, unit directions) (..., 3) in the camera frame."""
        q = check_last_dim(pixels, 2, "pixels")
        h = np.concatenate([q, np.ones(q.shape[:-1] + (1,))], axis=-1)
        d = h @ np.linalg.inv(self.K).T @ self.R  # R^T (K^-1 h), row-vector form
        return np.broadcast_to(self.centre_m, d.shape), d / np.linalg.norm(d, axis=-1, keepdims=True)

    def to_original(self, pixels) -> np.ndarray:
        """Output pixels (..., 2) -> original pixels (..., 2); NaN where there is none (the ray
        misses the reference plane or the housing cannot image the point)."""
        origins, d = self.rays(pixels)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (self.reference_depth_m - origins[..., 2]) / d[..., 2]
        X = origins + np.where(s > 0, s, np.nan)[..., None] * d
        # outside the lens's field of view the distortion polynomial folds back onto the sensor:
        # no original pixel there (beyond the sensor edge is fine: remap's border handles it)
        v = self.camera.air_directions(X)
        px = self.camera.pinhole.project(v)
        return np.where(self.camera.pinhole.in_view(v)[..., None], px, np.nan)

    def from_original(self, pixels) -> np.ndarray:
        """Original pixels (..., 2) -> output pixels (..., 2), exact inverse of :meth:`to_original`."""
        rays = self.camera.backproject(check_last_dim(pixels, 2, "pixels"))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (self.reference_depth_m - rays.origins[..., 2]) / rays.directions[..., 2]
            X = rays.origins + np.where(s > 0, s, np.nan)[..., None] * rays.directions
            return self.project(X)

    def project(self, points_cam) -> np.ndarray:
        """Points (..., 3) in the camera frame -> output pixels (..., 2) of this pinhole view."""
        p = (check_last_dim(points_cam, 3, "points") - self.centre_m) @ self.R.T @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(p[..., 2:] > 0, p[..., :2] / p[..., 2:], np.nan)

    def maps(self, *, grid_px: int = MAP_GRID_PX) -> tuple[np.ndarray, np.ndarray]:
        """``cv2.remap`` maps (h, w) float32 x and y of the original pixel for every output pixel;
        -1 where there is none. Exact at nodes every ``grid_px`` px, Catmull-Rom cubic in between
        (the map is smooth: :func:`map_interpolation_error` measures the difference)."""
        w, h, g = int(self.image_size[0]), int(self.image_size[1]), int(grid_px)
        Wx, kx = _catmull_rom(w, g)
        Wy, ky = _catmull_rom(h, g)
        nodes = self.to_original(np.stack(np.meshgrid(g * (kx - 1.0), g * (ky - 1.0)), axis=-1))
        bad = ~np.all(np.isfinite(nodes), axis=-1)
        nodes[bad] = 0.0
        # interpolated along x first (ky rows of w), then along y in blocks of rows: memory stays
        # at the two float32 outputs plus one block
        rows = [np.ascontiguousarray((Wx @ nodes[..., c].T).T) for c in range(2)]
        bad_rows = np.ascontiguousarray((abs(Wx) @ bad.T.astype(float)).T) if bad.any() else None
        out = [np.empty((h, w), np.float32) for _ in range(2)]
        for start in range(0, h, 256):
            block = Wy[start:start + 256]
            for c in range(2):
                out[c][start:start + 256] = block @ rows[c]
            if bad_rows is not None:  # an output pixel is invalid when any of its nodes is
                invalid = (abs(block) @ bad_rows) > 0
                for c in range(2):
                    out[c][start:start + 256][invalid] = -1.0
        return out[0], out[1]

    def to_dict(self) -> dict:
        return {"centre_m": self.centre_m.tolist(), "R": self.R.tolist(), "K": self.K.tolist(),
                "image_size": list(self.image_size), "reference_depth_m": self.reference_depth_m}


def _catmull_rom(n: int, g: int):
    """Sparse (n, k) matrix interpolating k nodes at positions g (j - 1), j = 0..k-1, to the
    positions 0..n-1 (Catmull-Rom: exact at the nodes, reproduces quadratics), and the node indices."""
    from scipy.sparse import csr_matrix

    t = np.arange(n) / g + 1.0
    i = np.floor(t).astype(int)
    f = t - i
    weights = np.stack([((-f + 2) * f - 1) * f / 2, ((3 * f - 5) * f * f + 2) / 2,
                        ((-3 * f + 4) * f + 1) * f / 2, (f - 1) * f * f / 2], axis=1)
    cols = i[:, None] + np.arange(-1, 3)
    k = int(cols.max()) + 1
    W = csr_matrix((weights.ravel(), (np.repeat(np.arange(n), 4), cols.ravel())), shape=(n, k))
    return W, np.arange(k)


def best_fit_centre(camera: RefractiveCamera, *, grid: int = 24) -> np.ndarray:
    """The point (3,) m, camera frame, closest in least squares to the rays in water of a
    ``grid`` x ``grid`` lattice of pixels over the image (the camera centre without a port)."""
    if camera.port is None:
        return np.zeros(3)
    w, h = camera.image_size
    px = np.stack(np.meshgrid(np.linspace(0, w - 1, grid), np.linspace(0, h - 1, grid)), axis=-1).reshape(-1, 2)
    rays = camera.backproject(px)
    o, d = rays.origins[rays.valid], rays.directions[rays.valid]
    P = np.eye(3) - d[:, :, None] * d[:, None, :]  # projectors orthogonal to each ray
    return np.linalg.solve(P.sum(axis=0), np.einsum("nij,nj->i", P, o))


def virtual_camera(camera: RefractiveCamera, depth_range_m, *, centre: str = "best-fit") -> ViewMap:
    """The corrected view of ``camera``: a virtual pinhole exact at the reference depth of
    ``depth_range_m`` (near, far) m, with the centre ``centre`` (see the module docstring)."""
    near_far = check_depth_range(depth_range_m, camera)
    if centre not in CENTRES:
        raise CorrectionError(f"virtual centre: expected one of {', '.join(CENTRES)}, got {centre!r}")
    C = best_fit_centre(camera) if centre == "best-fit" else np.zeros(3)
    z_ref = reference_depth(near_far)
    pin = camera.pinhole
    probe = ViewMap(camera, C, np.eye(3), np.eye(3), camera.image_size, z_ref)
    # virtual normalised coordinates of the principal point and its neighbours one pixel away
    xy = probe.from_original(np.array([[pin.cx, pin.cy], [pin.cx + 1.0, pin.cy], [pin.cx, pin.cy + 1.0]]))
    if not np.all(np.isfinite(xy)):
        raise CorrectionError("the principal point's ray does not reach the reference depth: check the rig")
    J = np.column_stack([xy[1] - xy[0], xy[2] - xy[0]])  # d(normalised) / d(pixel)
    scale = 1.0 / np.sqrt(abs(np.linalg.det(J)) * pin.fx * pin.fy)  # virtual focal / original focal
    fx, fy = pin.fx * scale, pin.fy * scale
    K = np.array([[fx, 0.0, pin.cx - fx * xy[0, 0]], [0.0, fy, pin.cy - fy * xy[0, 1]], [0.0, 0.0, 1.0]])
    return ViewMap(camera, C, np.eye(3), K, camera.image_size, z_ref)


@dataclass(frozen=True, eq=False)
class Rectification:
    """A rectified stereo pair of ``rig``: ``left``, ``right`` :class:`ViewMap` (each camera in its own frame),
    ``depth_range_m``, ``centre`` mode; rectified rows are epipolar lines (for points at the
    reference depth exactly, elsewhere to the residual); ``baseline_m`` of the virtual pair."""

    rig: StereoRig
    left: ViewMap
    right: ViewMap
    depth_range_m: tuple
    centre: str
    baseline_m: float

    def view(self, side: str) -> ViewMap:
        if side not in ("left", "right"):
            raise CorrectionError(f"side: expected 'left' or 'right', got {side!r}")
        return self.left if side == "left" else self.right

    def to_dict(self) -> dict:
        """JSON-ready; with the rig, so :func:`rectification_from_dict` rebuilds the exact maps."""
        return {"schema_version": 1, "kind": "uw_stereo.rectification", "centre": self.centre,
                "depth_range_m": list(self.depth_range_m), "baseline_m": self.baseline_m,
                "rig": self.rig.to_dict(), "left": self.left.to_dict(), "right": self.right.to_dict()}


def rectify(rig: StereoRig, depth_range_m, *, centre: str = "best-fit", alpha: float = 0.0,
            require_housings: bool = True) -> Rectification:
    """Correct both cameras of ``rig`` (:func:`virtual_camera`) and rectify the virtual pair.

    :param alpha: ``cv2.stereoRectify``'s free scaling: 0 keeps only valid pixels, 1 keeps every
        original pixel (with black borders).
    :param require_housings: refuse a rig without ports (an in-air calibration used on underwater
        images is the classic mistake); False rectifies it as a plain pinhole pair.
    """
    import cv2

    if not 0.0 <= float(alpha) <= 1.0:
        raise CorrectionError(f"alpha: expected 0..1, got {alpha}")
    if require_housings and (rig.left.port is None or rig.right.port is None):
        raise CorrectionError("the rig has no housing on the " + ("left" if rig.left.port is None else "right")
                              + " camera (an in-air calibration): correcting underwater images needs the "
                              "underwater calibration (python -m uw_stereo_addon calibrate)")
    vl = virtual_camera(rig.left, depth_range_m, centre=centre)
    vr = virtual_camera(rig.right, depth_range_m, centre=centre)
    # virtual frames: X_vl = X_l - C_l, X_vr = X_r - C_r = R X_vl + (R C_l + T - C_r)
    T_virtual = rig.R @ vl.centre_m + rig.T - vr.centre_m
    size = tuple(int(v) for v in rig.left.image_size)
    R1, R2, P1, P2, *_ = cv2.stereoRectify(vl.K.copy(), np.zeros(5), vr.K.copy(), np.zeros(5), size,
                                           rig.R.copy(), T_virtual.copy(), flags=cv2.CALIB_ZERO_DISPARITY,
                                           alpha=float(alpha))
    left = ViewMap(rig.left, vl.centre_m, R1, P1[:, :3], size, vl.reference_depth_m)
    right = ViewMap(rig.right, vr.centre_m, R2, P2[:, :3], size, vr.reference_depth_m)
    return Rectification(rig, left, right, check_depth_range(depth_range_m), centre, float(np.linalg.norm(T_virtual)))


def rectification_from_dict(data) -> Rectification:
    """The inverse of :meth:`Rectification.to_dict` (raises :class:`CorrectionError` on a bad file)."""
    from ..errors import RigFileError

    try:
        if data.get("kind") != "uw_stereo.rectification" or data.get("schema_version") != 1:
            raise CorrectionError("not a uw-stereo rectification file (kind uw_stereo.rectification, schema 1)")
        rig = StereoRig.from_dict(data["rig"])
        views = []
        for side, cam in (("left", rig.left), ("right", rig.right)):
            v = data[side]
            views.append(ViewMap(cam, np.array(v["centre_m"], dtype=float), np.array(v["R"], dtype=float),
                                 np.array(v["K"], dtype=float), tuple(int(x) for x in v["image_size"]),
                                 float(v["reference_depth_m"])))
        return Rectification(rig, views[0], views[1], check_depth_range(data["depth_range_m"]), str(data["centre"]),
                             float(data["baseline_m"]))
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        if isinstance(e, (CorrectionError, RigFileError)):
            raise
        raise CorrectionError(f"rectification file: missing or bad field ({e})") from None


def residual_map(view: ViewMap, depth_range_m, *, grid_px: int = 8, depths: int = 9) -> np.ndarray:
    """For original pixels on a grid every ``grid_px`` px: the worst distance (output px) between
    where ``view`` puts a point of the pixel's ray at any depth of ``depth_range_m`` and where the
    map puts the pixel (exact at the reference depth). (gh, gw) array, NaN where there is no ray."""
    near, far = check_depth_range(depth_range_m, view.camera)
    w, h = view.camera.image_size
    px = np.stack(np.meshgrid(np.arange(0, w, grid_px, dtype=float), np.arange(0, h, grid_px, dtype=float)), axis=-1)
    mapped = view.from_original(px)
    rays = view.camera.backproject(px)
    worst = np.zeros(px.shape[:-1])
    for z in 1.0 / np.linspace(1.0 / near, 1.0 / far, depths):
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z - rays.origins[..., 2]) / rays.directions[..., 2]
        s = np.where(s > 0, s, np.nan)  # that depth is not in the water along this ray (tilted port edges)
        seen = view.project(rays.origins + s[..., None] * rays.directions)
        worst = np.fmax(worst, np.linalg.norm(seen - mapped, axis=-1))
    worst[~np.all(np.isfinite(mapped), axis=-1)] = np.nan
    return worst


def map_interpolation_error(view: ViewMap, maps: tuple[np.ndarray, np.ndarray], *, samples: int = 2000,
                            seed: int = 0) -> float:
    """Largest distance (px) between the interpolated ``maps`` and the exact map at random pixels."""
    rng = np.random.default_rng(seed)
    w, h = view.image_size
    ij = np.column_stack([rng.integers(0, w, samples), rng.integers(0, h, samples)])
    exact = view.to_original(ij.astype(float))
    got = np.column_stack([maps[0][ij[:, 1], ij[:, 0]], maps[1][ij[:, 1], ij[:, 0]]])
    ok = np.all(np.isfinite(exact), axis=-1) & (got[:, 0] >= 0)
    return float(np.max(np.linalg.norm(got[ok] - exact[ok], axis=-1))) if ok.any() else float("nan")
