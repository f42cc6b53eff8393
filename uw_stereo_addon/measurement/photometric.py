"""Photo-consistent fits through the exact refractive projection: the base plane around clicked
substrate points, and the top of a specimen standing on it.

A clicked point is only as good as the click (0.3 px is careful work; a specimen's top is not even
a visible feature). Here a 3-D surface hypothesis is sampled on a grid of points (left camera frame,
m), each projected exactly into both ORIGINAL images; the hypothesis is moved until the two images
agree (least squares on the zero-mean, unit-variance intensities of each patch, i.e. normalised
cross-correlation). Perspective, slant and refraction are all in the projection, so no patch is
assumed to look alike in both images.

- :func:`fit_plane_photometric`: the plane through the substrate around the base points (a patch on
  the plane around each clicked left pixel's ray).
- :func:`fit_top`: the top of a specimen above that plane, modelled as a surface of revolution about
  the plane's normal (a cone or a spherical dome: PROFILES), fitted within ``radius_m`` of the top.
- :func:`refine_height`: a height's clicks moved onto both fits (the main job's refine modes
  'plane' and 'top', the height operator's "Fit Top and Base to the Images").

On the renders (benchmarks/measurement.py) heights from 0.3 px clicks come to about 0.1 mm this way,
against about 1 mm as clicked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.rig import StereoRig
from ..imaging.sampling import sample_bilinear
from ..io.arrays import check_last_dim
from .measures import MeasurementError, Plane, fit_plane

#: the finite-difference step of the parameters (mm, like the parameters): 0.01 px at a metre
STEP_MM = 0.01


@dataclass(frozen=True)
class PhotometricFit:
    """A fitted surface point set: ``points`` (N, 3) m, left camera frame, their ``left_px`` and
    ``right_px`` (N, 2) projections and the normalised cross-correlation of the two images over the
    fitted surface (1 = identical)."""

    points: np.ndarray
    left_px: np.ndarray
    right_px: np.ndarray
    correlation: float


def _smoothed(image: np.ndarray, blur_px: float) -> np.ndarray:
    """The image as float, smoothed by a Gaussian of ``blur_px`` (none when 0, the default:
    smoothing in the image blurs each view's own foreshortening of the surface, which biases the
    fits)."""
    import cv2

    if blur_px <= 0:
        return np.asarray(image, dtype=float)
    return cv2.GaussianBlur(np.ascontiguousarray(image, np.float32), (0, 0), blur_px).astype(float)


def _disagreement(rig: StereoRig, left: np.ndarray, right: np.ndarray, X: np.ndarray, groups: np.ndarray,
                  n_groups: int, weights: np.ndarray | None = None) -> np.ndarray:
    """Per sample point X (N, 3): left minus right intensity, each normalised to zero mean and unit
    variance within its group (a patch), times the sample's weight (default 1; the statistics are
    weighted alike, so a sample fading out changes the residuals smoothly); 0 where a point is not
    imaged in both."""
    a = sample_bilinear(left, rig.left.project(X).pixels)
    b = sample_bilinear(right, rig.right.project(rig.right_from_left(X)).pixels)
    w = np.ones(len(X)) if weights is None else weights
    ok = np.isfinite(a) & np.isfinite(b) & (w > 0)
    out = np.zeros(len(X))
    for g in range(n_groups):
        m = ok & (groups == g)
        if m.sum() < 8:
            continue
        wm = w[m] / w[m].sum()
        za, zb = a[m] - wm @ a[m], b[m] - wm @ b[m]
        sa, sb = np.sqrt(wm @ za**2), np.sqrt(wm @ zb**2)
        if sa <= 1e-9 or sb <= 1e-9:
            continue
        out[m] = w[m] * (za / sa - zb / sb)
    return out


def _least_squares(residuals, start: np.ndarray):
    """Levenberg-Marquardt with central differences of STEP_MM (the residuals are bilinear in the
    image, so the forward differences of the default would be one-sided on a pixel edge)."""
    from scipy.optimize import least_squares

    def jac(p):
        steps = STEP_MM * np.eye(len(p))
        return np.column_stack([(residuals(p + d) - residuals(p - d)) / (2 * STEP_MM) for d in steps])

    return least_squares(residuals, start, jac=jac, method="lm")


def _frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane of ``normal``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(normal, e1)


def _water_index(rig: StereoRig) -> float:
    return rig.left.port.n_water if rig.left.port is not None else 1.0


def _footprint_m(rig: StereoRig, point: np.ndarray) -> float:
    """The size (m) of one left-image pixel at ``point`` (left frame), in water (about: the port
    magnifies by the water's index)."""
    return float(np.linalg.norm(point)) / (rig.left.pinhole.fx * _water_index(rig))


#: samples seen more obliquely than the first angle (deg from the surface normal) by either camera
#: (or from behind) are left out; their weight rises smoothly to 1 at the second
GRAZING_DEG = (75.0, 60.0)


def _seen_by_both(rig: StereoRig, X: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The weight (N,) in [0, 1] of each surface point X (N, 3) (left frame, m) with outward
    ``normal`` (N, 3): how squarely both cameras see it (from their centres of projection: the port
    bends the rays by far less than these margins)."""
    unit = normal / np.linalg.norm(normal, axis=1, keepdims=True)
    lo, hi = np.cos(np.radians(GRAZING_DEG))
    weight = np.ones(len(X))
    for centre in (np.zeros(3), rig.left_from_right(np.zeros(3))):
        view = centre - X
        cos = np.einsum("ni,ni->n", unit, view) / np.linalg.norm(view, axis=1)
        t = np.clip((cos - lo) / (hi - lo), 0.0, 1.0)
        weight *= t * t * (3 - 2 * t)  # smoothstep
    return weight


def _mean_square(r: np.ndarray) -> float:
    """Mean square of the residuals of the samples used (inf when none was)."""
    used = r != 0
    return float(np.mean(r[used] ** 2)) if used.any() else float("inf")


def _correlation(r: np.ndarray) -> float:
    # for unit-variance a and b, mean((a - b)^2) = 2 (1 - ncc)
    return 1.0 - _mean_square(r) / 2.0


def fit_plane_photometric(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, left_px, plane: Plane,
                          *, half_px: float = 7.0, blur_px: float = 0.0) -> tuple[Plane, PhotometricFit]:
    """The plane through the substrate around base points clicked at ``left_px`` (N >= 3, 2) in the
    left image, starting from ``plane`` (e.g. fitted to their triangulated clicks): a square patch
    of (2 half_px)^2 left pixels on the plane around each click's ray. Returns the fitted plane (its
    residual statistics are those of the patches' centres: 0) and the patches' centres (the rays'
    points on it; their right pixels are where the clicks' matches lie)."""
    q = check_last_dim(left_px, 2, "left_px").reshape(-1, 2)
    if len(q) < 3:
        raise MeasurementError(f"a plane needs 3 or more base points, got {len(q)}")
    rays = rig.left.backproject(q)
    if not rays.valid.all():
        raise MeasurementError("a base point has no ray into the water: check the clicks")
    L, R = _smoothed(left_image, blur_px), _smoothed(right_image, blur_px)
    n0, d0 = plane.normal, plane.d
    e1, e2 = _frame(n0)
    centre0 = _ray_plane(rays, n0, d0)
    step = _footprint_m(rig, centre0.mean(axis=0))
    g = np.arange(-half_px, half_px + 0.5) * step
    u, v = (w.ravel() for w in np.meshgrid(g, g))
    groups = np.repeat(np.arange(len(q)), len(u))

    def plane_of(p):  # p: tilts about e1, e2 (mm of lift per m) and a shift along the normal (mm)
        n = n0 + p[0] * 1e-3 * e1 + p[1] * 1e-3 * e2
        n /= np.linalg.norm(n)
        return n, d0 + p[2] * 1e-3

    def samples(p):
        n, d = plane_of(p)
        a1, a2 = _frame(n)
        c = _ray_plane(rays, n, d)
        return (c[:, None, :] + u[None, :, None] * a1 + v[None, :, None] * a2).reshape(-1, 3), c

    def residuals(p):
        return _disagreement(rig, L, R, samples(p)[0], groups, len(q))

    fit = _least_squares(residuals, np.zeros(3))
    n, d = plane_of(fit.x)
    centres = samples(fit.x)[1]
    if not np.all(np.isfinite(centres)):
        raise MeasurementError("the base plane fit left the rays of the base points (a plane seen edge-on?)")
    fitted = Plane(normal=n, d=float(d), rms_m=0.0, mean_abs_m=0.0, max_abs_m=0.0, count=len(q))
    return fitted, PhotometricFit(points=centres, left_px=q.copy(),
                                  right_px=rig.right.project(rig.right_from_left(centres)).pixels,
                                  correlation=_correlation(fit.fun))


def _ray_plane(rays, n: np.ndarray, d: float) -> np.ndarray:
    s = (d - rays.origins @ n) / (rays.directions @ n)
    return rays.origins + s[:, None] * rays.directions


#: the profiles of :func:`fit_top`: the drop (mm) below the top at radius r (mm) for a profile
#: parameter p (mm), the drop at the fit radius rho (the sphere's radius is then rho^2 / 2p, at
#: least rho)
PROFILES = {
    "cone": lambda r, rho, p: p * r / rho,
    "dome": lambda r, rho, p: _sphere_drop(r, rho**2 / (2 * np.clip(p, 1e-6, rho / 2))),
}
#: the starts of the profile's parameter scanned, as fractions of the clicked height
DROP_SCAN = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8)


def _sphere_drop(r: np.ndarray, radius: float) -> np.ndarray:
    return radius - np.sqrt(np.maximum(radius**2 - r**2, 0.0))


@dataclass(frozen=True)
class TopFit(PhotometricFit):
    """:class:`PhotometricFit` of a specimen's top, with the profile that fitted best (a key of
    PROFILES)."""

    profile: str = ""


def fit_top(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, top, plane: Plane, radius_m: float, *,
            profiles=tuple(PROFILES), blur_px: float = 0.0) -> TopFit:
    """The top of a specimen standing on ``plane``: its highest point (left frame, m), starting from
    ``top`` (3,) (e.g. the triangulated click), the surface within ``radius_m`` of it modelled as a
    surface of revolution about the plane's normal with each of ``profiles`` (PROFILES: a cone, a
    spherical dome); the profile whose surface the two images agree on best wins. Returns the top
    as a single point with its two projections."""
    top = check_last_dim(top, 3, "top").reshape(3)
    if not radius_m > 0:
        raise MeasurementError(f"the top's fit radius must be positive, got {radius_m!r} m")
    unknown = [p for p in profiles if p not in PROFILES]
    if unknown or not profiles:
        raise MeasurementError(f"top profiles: expected some of {', '.join(PROFILES)}, got {list(profiles)}")
    L, R = _smoothed(left_image, blur_px), _smoothed(right_image, blur_px)
    n = plane.normal
    e1, e2 = _frame(n)
    step = _footprint_m(rig, top)  # one sample per pixel: sparser grids alias the texture (1.5 px: 0.1 mm more)
    g = np.arange(-radius_m, radius_m + step / 2, step)
    u, v = (w.ravel() for w in np.meshgrid(g, g))
    keep = np.hypot(u, v) <= radius_m
    u, v = u[keep], v[keep]
    if len(u) < 50:
        raise MeasurementError(f"the top's fit radius ({radius_m * 1e3:.1f} mm) covers too few pixels")
    r_mm, rho_mm = np.hypot(u, v) * 1e3, radius_m * 1e3
    outward = (np.outer(u, e1) + np.outer(v, e2)) / np.maximum(np.hypot(u, v), 1e-12)[:, None]
    groups = np.zeros(len(u), dtype=int)
    height_mm = max(float(top @ n - plane.d) * 1e3, 1.0)

    def samples(p, profile):  # p: the top's offset (mm, 3), the profile's parameter (mm)
        drop = profile(r_mm, rho_mm, p[3]) * 1e-3
        X = top + p[:3] * 1e-3 + np.outer(u, e1) + np.outer(v, e2) - np.outer(drop, n)
        slope = (profile(r_mm + 1e-3, rho_mm, p[3]) - profile(r_mm, rho_mm, p[3])) / 1e-3
        return X, _seen_by_both(rig, X, n + slope[:, None] * outward)

    # the clicked top's depth is the uncertain part (a 1 px disparity error is millimetres): the
    # start is the best of a scan along the left click's ray, +-3 px of disparity in 0.5 px steps
    ray = top / np.linalg.norm(top)
    depth_per_px = float(np.linalg.norm(top)) ** 2 / (rig.left.pinhole.fx * _water_index(rig) * rig.baseline_m)
    scan = np.arange(-3.0, 3.01, 0.5) * depth_per_px * 1e3  # mm along the ray
    fits = {}
    for name in profiles:
        def residuals(p, f=PROFILES[name]):
            X, weights = samples(p, f)
            return _disagreement(rig, L, R, X, groups, 1, weights)

        starts = [np.concatenate([t * ray, [f * height_mm]]) for t in scan for f in DROP_SCAN]
        start = min(starts, key=lambda p: _mean_square(residuals(p)))
        fits[name] = _least_squares(residuals, start)
    name = min(fits, key=lambda k: _mean_square(fits[k].fun))  # not the cost: the samples seen differ
    fit = fits[name]
    X = (top + fit.x[:3] * 1e-3).reshape(1, 3)
    return TopFit(points=X, left_px=rig.left.project(X).pixels,
                  right_px=rig.right.project(rig.right_from_left(X)).pixels, correlation=_correlation(fit.fun),
                  profile=name)


#: fits whose two images agree less than this (normalised cross-correlation) are reported
MIN_CORRELATION = 0.95
#: the top is fitted within this fraction of its distance (along the plane) to the nearest base point
TOP_RADIUS_FRACTION = 0.5


def refine_height(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, left_px, right_px, *,
                  plane_points=None, top: bool = True) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The clicks of a height (the top first, then 3 or more base points; (N, 2) ORIGINAL pixels of
    each image) refined by the photometric fits: the base points marked in ``plane_points`` (bool,
    one per base point; default all) are moved onto the substrate's plane fitted around them (their
    left clicks kept, their right pixels where the plane puts them), and with ``top`` the top is
    moved (in both images) to the fitted specimen's highest point above the plane of the base points.
    Triangulating the returned pixels gives the fitted points. Returns (left, right, warnings)."""
    from ..reconstruction.triangulation import triangulate

    ql = check_last_dim(left_px, 2, "left_px").reshape(-1, 2).astype(float)
    qr = check_last_dim(right_px, 2, "right_px").reshape(-1, 2).astype(float)
    if len(ql) < 4 or len(ql) != len(qr):
        raise MeasurementError(f"a height needs the top point and 3 or more base points, got {len(ql)} point(s)")
    marked = np.ones(len(ql) - 1, dtype=bool) if plane_points is None else np.asarray(plane_points, dtype=bool)
    if marked.shape != (len(ql) - 1,):
        raise MeasurementError(f"plane_points: one flag per base point ({len(ql) - 1}), got {marked.shape}")
    ql, qr, warnings = ql.copy(), qr.copy(), []
    tri = triangulate(rig, ql, qr)
    if not tri.valid.all():
        raise MeasurementError("point(s) " + ", ".join(str(i + 1) for i in np.flatnonzero(~tri.valid))
                               + " do not triangulate in the water: check the clicks")
    base = np.flatnonzero(marked) + 1
    if 0 < len(base) < 3:
        raise MeasurementError(f"the base plane is fitted around 3 or more base points, {len(base)} are marked")
    if len(base):
        _, fit = fit_plane_photometric(rig, left_image, right_image, ql[base], fit_plane(tri.points[base]))
        qr[base] = fit.right_px
        if fit.correlation < MIN_CORRELATION:
            warnings.append(f"the images agree only {fit.correlation:.2f} on the base plane around the base points "
                            f"(not a plane there?)")
    # the plane of all base points as measure_height will fit it (the marked ones now on the fitted plane)
    plane = fit_plane(triangulate(rig, ql[1:], qr[1:]).points) if len(base) else fit_plane(tri.points[1:])
    if top:
        apex = tri.points[0]
        offsets = tri.points[1:] - apex
        along = offsets - np.outer(offsets @ plane.normal, plane.normal)
        radius = TOP_RADIUS_FRACTION * float(np.min(np.linalg.norm(along, axis=1)))
        fit = fit_top(rig, left_image, right_image, apex, plane, radius)
        if not np.all(np.isfinite(fit.left_px)) or not np.all(np.isfinite(fit.right_px)):
            raise MeasurementError("the fitted top is not seen by both cameras: check the top's clicks")
        ql[0], qr[0] = fit.left_px[0], fit.right_px[0]
        if fit.correlation < MIN_CORRELATION:
            warnings.append(f"the images agree only {fit.correlation:.2f} on the fitted top ({fit.profile}): the "
                            f"specimen may not be a cone or dome about the plane's normal")
    return ql, qr, warnings
