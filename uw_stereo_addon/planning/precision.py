"""Predicted precision of a stereo rig over its working volume, before any image is taken.

For a point X (left camera = rig frame, metres) seen by both cameras through their ports, the exact
projections p(X) = (left px, right px) have the Jacobian J = dp/dX (4 x 3). With independent pixel
noise ``pixel_sigma`` in every image coordinate, the triangulated point has the covariance

    C_pixels = sigma^2 (J^T J)^-1          (what :func:`triangulate` reports for a real match)

and, where the rig carries its calibration's covariance S of the parameters q
(reconstruction.uncertainty), the point moves by dX = G dq with G = -(J^T J)^-1 J^T dp/dq, so

    C_calibration = G S G^T.

A length L between two points a = X - L/2 u and b = X + L/2 u (unit u) has the variance
u^T (C_a + C_b) u from the pixels (the two ends are clicked independently) and
|u^T (H_b - H_a)|^2 from the calibration (H = G S^(1/2): both ends move with the same parameters, so
most of a calibration's error cancels in a short length and not in a long one). Each grid point's
length sigma is over a set of orientations u (:func:`directions`): the mean and the worst, where
the length fits in the overlap (both ends seen by both cameras) in every one of them.

"Depth" is along the line from the middle of the two camera centres to the point, "lateral" the
RMS of the two directions across it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import ValueRangeError
from ..geometry.rig import StereoRig
from ..reconstruction.triangulation import in_water
from ..reconstruction.uncertainty import calibration_covariance, perturbed

#: grid points the planner takes at once (the fields are a few hundred bytes per point)
MAX_GRID_POINTS = 2_000_000


@dataclass(frozen=True)
class Grid:
    """A regular grid in the rig frame: ``x_m``, ``y_m``, ``z_m`` (low, high) metres and ``shape``
    (points along x, y, z)."""

    x_m: tuple[float, float]
    y_m: tuple[float, float]
    z_m: tuple[float, float]
    shape: tuple[int, int, int]

    def __post_init__(self):
        for name in ("x_m", "y_m", "z_m"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueRangeError(f"grid {name[0]}: expected low < high metres, got {lo}, {hi}")
        if self.z_m[1] <= 0:
            raise ValueRangeError(f"grid z: the range {self.z_m} m is behind the cameras (z is forward)")
        if len(self.shape) != 3 or any(int(n) != n or n < 2 for n in self.shape):
            raise ValueRangeError(f"grid shape: expected 3 whole numbers of at least 2, got {self.shape}")
        if int(np.prod(self.shape)) > MAX_GRID_POINTS:
            raise ValueRangeError(f"grid shape {self.shape}: {int(np.prod(self.shape))} points, at most "
                                  f"{MAX_GRID_POINTS} at once; use a coarser grid")

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(np.linspace(*getattr(self, k), n) for k, n in zip(("x_m", "y_m", "z_m"), self.shape))

    @property
    def spacing_m(self) -> np.ndarray:
        return np.array([(getattr(self, k)[1] - getattr(self, k)[0]) / (n - 1)
                         for k, n in zip(("x_m", "y_m", "z_m"), self.shape)])

    def points(self) -> np.ndarray:
        """(nx * ny * nz, 3) metres, x slowest (C order of ``shape``)."""
        return np.stack(np.meshgrid(*self.axes(), indexing="ij"), axis=-1).reshape(-1, 3)


def directions(count: int = 13) -> np.ndarray:
    """(count, 3) unit vectors spread evenly over a hemisphere (a length has no sign). 13 gives the
    cube's 3 axes, 4 body diagonals and 6 face diagonals; other counts a Fibonacci spiral."""
    if count == 13:
        v = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1), (1, 1, -1), (1, -1, 1), (-1, 1, 1), (1, 1, 0), (1, -1, 0),
             (1, 0, 1), (1, 0, -1), (0, 1, 1), (0, 1, -1)]
        d = np.array(v, dtype=float)
        return d / np.linalg.norm(d, axis=1, keepdims=True)
    if count < 1:
        raise ValueRangeError(f"directions: expected at least 1, got {count}")
    k = np.arange(count) + 0.5
    z = k / count  # uniform in z over the upper hemisphere
    phi = np.pi * (3 - np.sqrt(5)) * k
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def observe(rig: StereoRig, points) -> tuple[np.ndarray, np.ndarray]:
    """Exact pixels (N, 4) (left x, y, right x, y) of points (N, 3) m of the rig frame, and (N,)
    True where both cameras image the point inside their images, through water."""
    X = np.asarray(points, dtype=float).reshape(-1, 3)
    pl = rig.left.project(X)
    pr = rig.right.project(rig.right_from_left(X))
    q = np.concatenate([pl.pixels, pr.pixels], axis=1)
    with np.errstate(invalid="ignore"):
        ok = pl.valid & pr.valid & rig.left.pinhole.in_image(pl.pixels) & rig.right.pinhole.in_image(pr.pixels)
    ok[ok] &= in_water(rig, X[ok])
    return q, ok


def _pixel_jacobian(rig: StereoRig, X: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 4, 3) dp/dX by central differences (steps of 1e-5 of the distance)."""
    h = 1e-5 * np.maximum(np.linalg.norm(X, axis=1), 0.01)
    J = np.empty((len(X), 4, 3))
    for k in range(3):
        dX = np.zeros_like(X)
        dX[:, k] = h
        J[:, :, k] = (observe(rig, X + dX)[0] - observe(rig, X - dX)[0]) / (2 * h[:, None])
    return J


def _parameter_jacobian(rig: StereoRig, X: np.ndarray, names, sigmas) -> np.ndarray:
    """(N, 4, P) dp/dq at fixed X, central differences of +- each parameter's sigma (as
    reconstruction.uncertainty.calibration_sigma does); a left parameter moves only the left pixels,
    a right or rig one only the right ones."""
    Jq = np.zeros((len(X), 4, len(names)))
    for j, (name, s) in enumerate(zip(names, sigmas)):
        if s == 0.0:
            continue
        for sign in (1.0, -1.0):
            r = perturbed(rig, name, sign * s)
            if not name.startswith(("right.", "rig.")):
                Jq[:, :2, j] += sign * r.left.project(X).pixels / (2 * s)
            if not name.startswith("left."):
                Jq[:, 2:, j] += sign * r.right.project(r.right_from_left(X)).pixels / (2 * s)
    return Jq


@dataclass(frozen=True)
class PointFields:
    """Per grid point (flattened, N): ``overlap`` (N,) bool; ``pixels`` (N, 4) exact projections;
    ``covariance_pixels`` (N, 3, 3) m^2 for the pixel sigma given; ``calibration_factor`` (N, 3, P)
    H = G S^(1/2), m (C_calibration = H H^T), or None without a calibration covariance. NaN outside
    the overlap."""

    overlap: np.ndarray
    pixels: np.ndarray
    covariance_pixels: np.ndarray
    calibration_factor: np.ndarray | None


def point_fields(rig: StereoRig, points, *, pixel_sigma: float, calibration: bool = True) -> PointFields:
    """The pixel and calibration shares of the triangulated points' uncertainty at ``points``
    (N, 3) m of the rig frame (see the module docstring)."""
    if not (np.isfinite(pixel_sigma) and pixel_sigma > 0):
        raise ValueRangeError(f"pixel_sigma: expected positive pixels, got {pixel_sigma}")
    X = np.asarray(points, dtype=float).reshape(-1, 3)
    q, ok = observe(rig, X)
    idx = np.flatnonzero(ok)
    J = _pixel_jacobian(rig, X[idx], q[idx])
    A = np.einsum("nki,nkj->nij", J, J)
    good = np.linalg.cond(A) < 1e12  # rays that meet at a useful angle
    idx, J, A = idx[good], J[good], A[good]
    overlap = np.zeros(len(X), dtype=bool)
    overlap[idx] = True
    Ainv = np.linalg.inv(A)
    cov = np.full((len(X), 3, 3), np.nan)
    cov[idx] = Ainv * pixel_sigma**2
    factor = None
    cov_cal = calibration_covariance(rig) if calibration else None
    if cov_cal is not None:
        names, S = cov_cal
        w, V = np.linalg.eigh(S)
        root = V * np.sqrt(np.clip(w, 0.0, None))  # S = root root^T
        Jq = _parameter_jacobian(rig, X[idx], names, np.sqrt(np.clip(np.diag(S), 0.0, None)))
        G = -np.einsum("nij,nkj,nkp->nip", Ainv, J, Jq)
        factor = np.full((len(X), 3, len(names)), np.nan)
        factor[idx] = G @ root
    return PointFields(overlap, q, cov, factor)


class _Shifter:
    """Trilinear values of per-point fields (nx, ny, nz, M) at every grid index + an offset (3,)
    (in grid steps): NaN where that leaves the grid or touches a NaN grid point. The fields are
    padded with NaN once per call, so each of the 8 corners is a view, not a copy."""

    def __init__(self, shape: tuple[int, int, int], max_offset: np.ndarray):
        self.shape = shape
        self.pad = [int(min(np.ceil(m) + 1, n)) for m, n in zip(max_offset, shape)]

    def __call__(self, field: np.ndarray, offset: np.ndarray) -> np.ndarray:
        padded = np.pad(field, [(p, p) for p in self.pad] + [(0, 0)], constant_values=np.nan)
        base = np.floor(offset).astype(int)
        frac = offset - base
        out = np.zeros(field.shape, dtype=field.dtype)
        for corner in np.ndindex(2, 2, 2):
            w = np.prod([f if c else 1 - f for c, f in zip(corner, frac)])
            if w == 0.0:
                continue
            start = [p + k + c for p, k, c in zip(self.pad, base, corner)]
            if any(s0 < 0 or s0 + n > len_ for s0, n, len_ in zip(start, self.shape, padded.shape)):
                out[:] = np.nan  # the whole shifted grid is beyond the padding: outside everywhere
                continue
            view = padded[start[0]:start[0] + self.shape[0], start[1]:start[1] + self.shape[1],
                          start[2]:start[2] + self.shape[2]]
            out += w * view
        return out


@dataclass(frozen=True)
class VolumePrediction:
    """What :func:`predict_volume` returns; every array has the grid's shape (nx, ny, nz), NaN
    outside the overlap (or where no orientation of the length fits in it). Millimetres.

    - ``overlap``: both cameras image the point through water, inside their images;
    - ``depth_*_mm``, ``lateral_*_mm``: 1-sigma point precision (see the module docstring) from the
      pixels, the calibration, and both (``_pixels``, ``_calibration``, ``_total``);
    - ``length_{mean,worst}_*_mm``: 1-sigma of a length of ``length_m`` centred on the point, the
      mean and the worst over its orientations, same three shares; only where every orientation
      fits with both ends in the overlap (``length_orientations``: how many do);
    - ``pinhole_error_{mean,worst}_pct``: the systematic length error of a pinhole-absorbed
      calibration (planning.pinhole), the mean over orientations and the largest in magnitude (signed).

    The calibration shares are None without a calibration covariance, the pinhole ones where none
    was asked for (or the rig is in air)."""

    grid: Grid
    pixel_sigma: float
    length_m: float
    directions: np.ndarray
    centre_m: np.ndarray  # (3,) the middle of the two camera centres, rig frame
    overlap: np.ndarray
    fields: dict  # name (above) -> array of the grid's shape


def _axes_sigmas(X: np.ndarray, C: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth and lateral sigmas (N,) of covariances C (N, 3, 3) at points X (N, 3)."""
    u = X - centre
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    along = np.einsum("ni,nij,nj->n", u, C, u)
    across = np.trace(C, axis1=1, axis2=2) - along
    return np.sqrt(np.clip(along, 0, None)), np.sqrt(np.clip(across, 0, None) / 2)


def check_settings(pixel_sigma: float, length_m: float, orientations: int) -> None:
    """Refuse settings :func:`predict_volume` cannot use, naming them (before any work)."""
    if not (np.isfinite(pixel_sigma) and pixel_sigma > 0):
        raise ValueRangeError(f"pixel_sigma: expected positive pixels, got {pixel_sigma}")
    if not (np.isfinite(length_m) and length_m > 0):
        raise ValueRangeError(f"length: expected a positive length in metres, got {length_m}")
    if orientations < 1:
        raise ValueRangeError(f"orientations: expected at least 1, got {orientations}")


def predict_volume(rig: StereoRig, grid: Grid, *, pixel_sigma: float = 0.3, length_m: float = 0.5,
                   orientations: int = 13, calibration: bool = True, pinhole_rig: StereoRig | None = None
                   ) -> VolumePrediction:
    """Point and length precision of ``rig`` over ``grid`` (see :class:`VolumePrediction`).

    :param pixel_sigma: 1-sigma of a clicked or matched point in every image coordinate (px).
    :param length_m: the length predicted (e.g. 0.5 for a scale bar, 0.3 for a fish).
    :param calibration: include the calibration's share where the rig carries its covariance.
    :param pinhole_rig: a pinhole-absorbed calibration of the same rig (planning.pinhole); its
        systematic length error is mapped too.
    """
    check_settings(pixel_sigma, length_m, orientations)
    X = grid.points()
    pf = point_fields(rig, X, pixel_sigma=pixel_sigma, calibration=calibration)
    shape = grid.shape
    centre = rig.left_from_right(np.zeros(3)) / 2
    idx = np.flatnonzero(pf.overlap)
    out: dict = {}

    def volume(values_at_idx):
        v = np.full(len(X), np.nan)
        v[idx] = values_at_idx
        return v.reshape(shape)

    covs = {"pixels": pf.covariance_pixels[idx]}
    if pf.calibration_factor is not None:
        H = pf.calibration_factor[idx]
        covs["calibration"] = H @ np.swapaxes(H, 1, 2)
        covs["total"] = covs["pixels"] + covs["calibration"]
    for share, C in covs.items():
        depth, lateral = _axes_sigmas(X[idx], C, centre)
        out[f"depth_{share}_mm"], out[f"lateral_{share}_mm"] = volume(depth * 1e3), volume(lateral * 1e3)

    # per orientation u, the per-point fields a length along u needs, shifted to its two ends:
    # u^T C_pixels u, u^T H (P values) and the pinhole rig's systematic point error (3)
    E = None
    if pinhole_rig is not None:
        from .pinhole import pinhole_points

        E = np.full((len(X), 3), np.nan)
        E[idx] = pinhole_points(pinhole_rig, pf.pixels[idx]) - X[idx]
    H = pf.calibration_factor
    n_cal = 0 if H is None else H.shape[2]
    D = directions(orientations)
    step = grid.spacing_m
    shift = _Shifter(shape, length_m / 2 / step)
    sig_pix, sig_cal, err_pct = [], [], []
    for u in D:
        parts = [np.einsum("i,nij,j->n", u, pf.covariance_pixels, u)[:, None]]
        if n_cal:
            parts.append(np.einsum("i,nip->np", u, H))
        if E is not None:
            parts.append(E)
        field = np.concatenate(parts, axis=1).reshape(*shape, -1)
        half = length_m / 2 * u / step
        a, b = shift(field, -half), shift(field, half)
        sig_pix.append(np.sqrt(a[..., 0] + b[..., 0]))
        if n_cal:
            g = b[..., 1:1 + n_cal] - a[..., 1:1 + n_cal]
            sig_cal.append(np.sqrt(np.sum(g * g, axis=-1)))
        if E is not None:
            measured = np.linalg.norm(length_m * u + b[..., -3:] - a[..., -3:], axis=-1)
            err_pct.append((measured / length_m - 1) * 100)
    sig_pix = np.array(sig_pix)
    fits = np.isfinite(sig_pix)
    count = fits.sum(axis=0)
    out["length_orientations"] = count

    def mean_worst(stack, name, signed=False):
        stack = np.where(fits, stack, np.nan)
        with warnings.catch_warnings():  # all-NaN points (no orientation fits) stay NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(stack, axis=0)
            if signed:
                pick = np.nanargmax(np.where(fits, np.abs(stack), -1.0), axis=0)
                worst = np.take_along_axis(stack, pick[None], axis=0)[0]
            else:
                worst = np.nanmax(stack, axis=0)
        out[f"{name.format('mean')}"] = np.where(count == len(D), mean, np.nan)
        out[f"{name.format('worst')}"] = np.where(count == len(D), worst, np.nan)

    mean_worst(sig_pix * 1e3, "length_{}_pixels_mm")
    if n_cal:
        sig_cal = np.array(sig_cal)
        mean_worst(sig_cal * 1e3, "length_{}_calibration_mm")
        mean_worst(np.sqrt(sig_pix**2 + sig_cal**2) * 1e3, "length_{}_total_mm")
    if pinhole_rig is not None:
        mean_worst(np.array(err_pct), "pinhole_error_{}_pct", signed=True)
    return VolumePrediction(grid, float(pixel_sigma), float(length_m), D, centre, pf.overlap.reshape(shape), out)


def length_sigma(rig: StereoRig, a, b, *, pixel_sigma: float, calibration: bool = True
                 ) -> tuple[np.ndarray, np.ndarray | None]:
    """Predicted 1-sigma (m) of lengths between points ``a`` and ``b`` (N, 3) m of the rig frame,
    from the pixels (ends clicked independently with ``pixel_sigma`` px) and from the calibration
    (None without its covariance): the exact form of the grid's length fields, at given ends. NaN
    where an end is outside the overlap."""
    a, b = np.asarray(a, dtype=float).reshape(-1, 3), np.asarray(b, dtype=float).reshape(-1, 3)
    pf = point_fields(rig, np.concatenate([a, b]), pixel_sigma=pixel_sigma, calibration=calibration)
    n = len(a)
    d = b - a
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    C = pf.covariance_pixels[:n] + pf.covariance_pixels[n:]
    pixels = np.sqrt(np.einsum("ni,nij,nj->n", u, C, u))
    if pf.calibration_factor is None:
        return pixels, None
    g = np.einsum("ni,nip->np", u, pf.calibration_factor[n:] - pf.calibration_factor[:n])
    return pixels, np.sqrt(np.sum(g * g, axis=1))
