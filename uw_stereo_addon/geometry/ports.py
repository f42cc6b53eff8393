"""Flat-port housing geometry and the refractive index of water.

A flat port is a plane-parallel glass slab in front of the lens. In the camera frame (OpenCV,
metres) it is described by (the quantities and order of COLMAP's refractive FLATPORT model
Nx, Ny, Nz, int_dist, int_thick, na, ng, nw):

- ``normal``: unit normal of the glass, pointing from the camera out into the water (n_z > 0);
- ``interface_distance_m``: distance d from the centre of projection to the INNER glass surface,
  measured along the normal (the inner surface is the plane {X : n.X = d});
- ``glass_thickness_m``: thickness t of the glass (outer surface {X : n.X = d + t});
- ``n_air``, ``n_glass``, ``n_water``: refractive indices inside the housing, of the glass and of
  the water (the outside medium: 1.0 for a housing in air).

Every port type (this one, :class:`~.dome.DomePort`) offers the same methods, which are all the
layers above use (docs/architecture.md, "Ports"): ``trace`` (rays in air -> rays outside),
``air_directions`` (points outside -> rays in air), ``in_water`` (is a point beyond the glass),
``axis`` and ``water_depth_m`` (depths along the axis beyond which every point is outside),
``describe`` and ``to_dict``. The outside medium is ``n_water``; ``dataclasses.replace(port,
n_water=1.0)`` is the same housing in air.

The forward solve (``air_directions``) of the flat port: the whole light path lies in the plane of
refraction (through the centre of projection, containing the normal n and the point). In that plane
Snell's law says that beta = n_air sin(a_air) = n_glass sin(a_glass) = n_water sin(a_water) is the
same in every medium, and the radial distance from the normal axis that the ray covers is::

    f = d tan(a_air) + t tan(a_glass) + L tan(a_water),    L = n.X - d - t  (depth beyond the glass)

which must equal the radial distance r of the point. We solve for u = tan of the ray angle in the
medium of LOWEST index n_min (air, normally). Each medium's run is then c n_min u / sqrt(n^2 +
(n^2 - n_min^2) u^2): linear in u for n = n_min, concave otherwise. So f(u) is increasing and
concave, f(0) = -r and f(u) <= u f'(0): Newton's iteration started at the paraxial guess
u_0 = r / f'(0) stays left of the root and climbs to it monotonically and quadratically, with no
overshoot to guard against (5-8 iterations). Agrawal et al. (CVPR 2012) reduce the same equation to
a degree-12 polynomial; this 1-D monotone solve is equivalent and vectorises better.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import HousingGeometryError
from ..io.arrays import check_last_dim
from .snell import Rays, invalid_to_nan, refract

#: Tolerance on |normal| - 1; normals are never silently renormalised.
UNIT_TOLERANCE = 1e-9

_MAX_NEWTON = 100


def check_indices(port) -> None:
    """Make ``port.n_air``, ``n_glass``, ``n_water`` floats, each finite and >= 1 (frozen dataclass)."""
    for name in ("n_air", "n_glass", "n_water"):
        v = float(getattr(port, name))
        if not np.isfinite(v) or v < 1.0:
            raise HousingGeometryError(f"{name}: a refractive index must be finite and >= 1, got {v}")
        object.__setattr__(port, name, v)


def check_distances(port, names) -> None:
    """Make each named attribute of ``port`` a float, finite and >= 0 (metres)."""
    for name in names:
        v = float(getattr(port, name))
        if not np.isfinite(v) or v < 0:
            raise HousingGeometryError(f"{name}: must be a finite distance >= 0 in metres, got {v}")
        object.__setattr__(port, name, v)


def distance_tilt_text(parameters: dict, prefix: str, distance: str, truth=None) -> str:
    """'d = .. +- .. mm, tilt = .. +- .. deg' of a plane's calibrated distance ``<prefix>.<distance>``
    and ``<prefix>.tilt_deg`` ({name: (value, sigma)}, m and deg), with the truth (d m, tilt deg)."""
    d, sd = parameters[f"{prefix}.{distance}"]
    tilt, st = parameters[f"{prefix}.tilt_deg"]
    text = f"d = {d * 1e3:.2f} +- {sd * 1e3:.2f} mm, tilt = {tilt:.2f} +- {st:.2f} deg"
    return text if truth is None else text + f" (true {truth[0] * 1e3:.2f} mm, {truth[1]:.2f} deg)"


def tangents_normal(a: float, b: float) -> np.ndarray:
    """The unit normal (a, b, 1) / |(a, b, 1)|: a, b are the tangents of its tilt about y and x."""
    n = np.array([a, b, 1.0])
    return n / np.linalg.norm(n)


def normal_from_tilt(tilt_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    """Unit port normal tilted by ``tilt_deg`` away from the optical axis (+z), towards the
    direction ``azimuth_deg`` in the image plane (0 = +x, right; 90 = +y, down)."""
    t, a = np.radians(tilt_deg), np.radians(azimuth_deg)
    return np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])


@dataclass(frozen=True, kw_only=True, eq=False)
class FlatPort:
    """A flat glass port in the camera frame (see the module docstring for every field)."""

    normal: np.ndarray
    interface_distance_m: float
    glass_thickness_m: float
    n_air: float = 1.0
    n_glass: float = 1.49
    n_water: float = 1.333

    def __post_init__(self):
        n = np.array(self.normal, dtype=float).ravel()
        if n.shape != (3,) or not np.all(np.isfinite(n)):
            raise HousingGeometryError(f"normal: expected 3 finite numbers, got {self.normal!r}")
        norm = float(np.linalg.norm(n))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise HousingGeometryError(
                f"normal: must be a unit vector, |normal| = {norm:.12g}; normalise it before use"
            )
        if n[2] <= 0:
            raise HousingGeometryError(
                f"normal: must point forward into the water (n_z > 0, camera frame x right, y down, "
                f"z forward), got {n.tolist()}"
            )
        check_distances(self, ("interface_distance_m", "glass_thickness_m"))
        check_indices(self)
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)

    @property
    def tilt_deg(self) -> float:
        """Angle between the port normal and the optical axis, degrees."""
        return float(np.degrees(np.arccos(np.clip(self.normal[2], -1.0, 1.0))))

    @property
    def clearance_m(self) -> float:
        """Distance (m) from the centre of projection to the nearest point of the inner glass."""
        return self.interface_distance_m

    @property
    def outer_distance_m(self) -> float:
        """Distance from the centre of projection to the outer glass surface along the normal (m)."""
        return self.interface_distance_m + self.glass_thickness_m

    def equals(self, other: "FlatPort") -> bool:
        """Exact equality of every parameter."""
        return isinstance(other, FlatPort) and np.array_equal(self.normal, other.normal) and all(
            getattr(self, k) == getattr(other, k)
            for k in ("interface_distance_m", "glass_thickness_m", "n_air", "n_glass", "n_water")
        )

    kind = "flat"
    #: What a calibration estimates of a flat port: the normal (a, b, 1) / |(a, b, 1)| by its tangents
    #: a, b of the tilt about y and x, and the interface distance d (m).
    FREE = ("tilt_a", "tilt_b", "interface_distance_m")

    def free_values(self) -> np.ndarray:
        """The values (3,) of :attr:`FREE`."""
        n = self.normal
        return np.array([n[0] / n[2], n[1] / n[2], self.interface_distance_m])

    def with_free(self, values) -> "FlatPort":
        """The same port with the :attr:`FREE` parameters set to ``values`` (d clipped at 0)."""
        a, b, d = (float(v) for v in values)
        return replace(self, normal=tangents_normal(a, b), interface_distance_m=max(d, 0.0))

    @property
    def axis(self) -> np.ndarray:
        """The direction (3,) along which depths are measured: the port normal."""
        return self.normal

    @property
    def water_depth_m(self) -> float:
        """Points deeper than this along :attr:`axis` (m) are in the water: the outer surface."""
        return self.outer_distance_m

    def in_water(self, points_cam) -> np.ndarray:
        """True where points (..., 3), camera frame, m, lie beyond the outer glass surface."""
        return check_last_dim(points_cam, 3, "points_cam") @ self.normal > self.outer_distance_m

    def estimate_text(self, parameters: dict, prefix: str, truth: "FlatPort | None" = None) -> str:
        """This port's calibrated parameters with 1 sigma, from a calibration's ``parameters``
        ({name: (value, sigma)}, names ``<prefix>.interface_distance_m`` and ``<prefix>.tilt_deg``),
        mm and deg, and the truth where given."""
        return distance_tilt_text(parameters, prefix, "interface_distance_m",
                                  None if truth is None else (truth.interface_distance_m, truth.tilt_deg))

    def describe(self) -> str:
        """The port in one line for a user (mm, deg)."""
        return (f"flat port d={self.interface_distance_m * 1e3:.1f} mm, t={self.glass_thickness_m * 1e3:.1f} mm, "
                f"tilt={self.tilt_deg:.2f} deg, n_glass={self.n_glass:.4f}, n_water={self.n_water:.4f}")

    def to_dict(self) -> dict:
        """The rig file's ``port`` block (docs/file-formats.md)."""
        return {"type": self.kind, "normal": self.normal.tolist(), "interface_distance_m": self.interface_distance_m,
                "glass_thickness_m": self.glass_thickness_m, "n_air": self.n_air, "n_glass": self.n_glass,
                "n_water": self.n_water}

    # ------------------------------------------------------------------ rays in air -> rays in water
    def trace(self, directions) -> Rays:
        """Unit directions (..., 3) of rays leaving the centre of projection (camera frame) -> the
        rays in water (:class:`Rays`): intersect the inner plane, refract, cross the glass, refract."""
        v = np.asarray(directions, dtype=float)
        n = self.normal
        cos_a = v @ n
        valid = np.all(np.isfinite(v), axis=-1) & (cos_a > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            p_inner = v * (self.interface_distance_m / cos_a)[..., None]
            v_glass, ok_g = refract(v, n, self.n_air / self.n_glass)
            p_outer = p_inner + v_glass * (self.glass_thickness_m / (v_glass @ n))[..., None]
            v_water, ok_w = refract(v_glass, n, self.n_glass / self.n_water)
        return invalid_to_nan(Rays(p_outer, v_water, valid & ok_g & ok_w))

    # ------------------------------------------------------------------ points in water -> rays in air
    def air_directions(self, points_cam) -> np.ndarray:
        """Points in water (..., 3), camera frame, m -> unit directions (..., 3) of the rays in air
        (inside the housing) that reach them, by the monotone Newton solve of the module docstring;
        NaN where no ray can (inside or behind the port, beyond the critical angle)."""
        P = check_last_dim(points_cam, 3, "points_cam")
        n = self.normal
        d, t = self.interface_distance_m, self.glass_thickness_m
        na, ng, nw = self.n_air, self.n_glass, self.n_water
        z = P @ n
        radial = P - z[..., None] * n
        r = np.linalg.norm(radial, axis=-1)
        L = z - d - t
        reachable = np.isfinite(L) & (L > 0)
        L = np.where(reachable, L, 1.0)
        r = np.where(reachable, r, 0.0)

        # Media crossed, as (length along the normal, index). Air bounds the angle even when d = 0
        # (a ray cannot leave the lens at 90 degrees or more); a glass of zero thickness does not.
        media = [(d, na), (L, nw)] + ([(t, ng)] if t > 0 else [])
        n_min = min(idx for _, idx in media)
        # Unknown: u = tan of the ray angle in the medium of lowest index n_min. Each medium's radial
        # run is c * n_min u / sqrt(n^2 + (n^2 - n_min^2) u^2): linear for n = n_min, concave otherwise.
        terms = [(c, idx * idx, idx * idx - n_min * n_min) for c, idx in media]

        def f_and_slope(u, r, terms):
            f, df = -r, 0.0
            for c, a, b in terms:
                q = a + b * u * u
                sq = np.sqrt(q)
                f = f + c * n_min * u / sq
                df = df + c * n_min * a / (q * sq)
            return f, df

        # Reachable at all? A medium of index n_min with c > 0 makes the run unbounded (u -> infinity);
        # otherwise it saturates at sum(c n_min / sqrt(n^2 - n_min^2)) and farther points are not imaged.
        if not any(b == 0 and np.all(np.asarray(c) > 0) for c, a, b in terms):
            reachable &= sum(c * n_min / np.sqrt(b) for c, a, b in terms if b > 0) > r
        # f is concave and increasing, f(0) = -r, and f(u) <= u f'(0): Newton started at the root of
        # the tangent at 0 (the paraxial guess) stays left of the root and climbs to it monotonically.
        u = r / sum(c * n_min / np.sqrt(a) for c, a, b in terms)
        u = np.where(reachable, u, 0.0)
        idx = np.flatnonzero(reachable)
        for _ in range(_MAX_NEWTON):
            if idx.size == 0:
                break
            sub = [(np.ravel(c)[idx] if np.ndim(c) else c, a, b) for c, a, b in terms]
            ui = u.flat[idx]
            f, df = f_and_slope(ui, r.flat[idx], sub)
            step = -f / df
            u.flat[idx] = ui + np.maximum(step, 0.0)
            idx = idx[step > 1e-14 * (1.0 + ui)]
        beta = n_min * u / np.sqrt(1.0 + u * u)

        sin_a = beta / na
        cos_a = np.sqrt(1.0 - sin_a * sin_a)
        with np.errstate(divide="ignore", invalid="ignore"):
            e_r = np.where((r > 0)[..., None], radial / r[..., None], 0.0)
        v = cos_a[..., None] * n + sin_a[..., None] * e_r
        return np.where(reachable[..., None], v, np.nan)


# Quan & Fry (1995), Applied Optics 34(18):3477, empirical fit to Austin & Halikas' data:
# index of (sea) water relative to air for T in 0-30 degC, S in 0-35 psu, wavelength 400-700 nm.
_QF = (1.31405, 1.779e-4, -1.05e-6, 1.6e-8, -2.02e-6, 15.868, 0.01155, -0.00423, -4382.0, 1.1455e6)


def water_index(temperature_c: float = 20.0, salinity_psu: float = 0.0, wavelength_nm: float = 550.0) -> float:
    """Refractive index of water (relative to air) from temperature (degC), salinity (psu, ~ g/kg)
    and vacuum wavelength (nm), by Quan & Fry's empirical formula (accuracy ~1e-4 in its range).

    Fresh water at 20 degC, 589 nm gives 1.3330; sea water (35 psu, 15 degC, 550 nm) 1.3413.
    Outside T 0-30 degC, S 0-35 psu, 400-700 nm a :class:`HousingGeometryError` is raised rather
    than extrapolating.
    """
    T, S, lam = float(temperature_c), float(salinity_psu), float(wavelength_nm)
    for name, v, lo, hi in (("temperature_c", T, 0.0, 30.0), ("salinity_psu", S, 0.0, 35.0),
                            ("wavelength_nm", lam, 400.0, 700.0)):
        if not (lo <= v <= hi):
            raise HousingGeometryError(
                f"{name}: {v} is outside the validity range {lo}-{hi} of the Quan & Fry water-index "
                f"formula; give n_water directly instead"
            )
    n0, n1, n2, n3, n4, n5, n6, n7, n8, n9 = _QF
    return (n0 + (n1 + n2 * T + n3 * T * T) * S + n4 * T * T + (n5 + n6 * S + n7 * T) / lam
            + n8 / lam**2 + n9 / lam**3)


def flat_port_from_world_plane(R, T, normal_world, offset_m: float, glass_thickness_m: float, *,
                               n_air: float = 1.0, n_glass: float = 1.49, n_water: float = 1.333) -> FlatPort:
    """The :class:`FlatPort` of a camera looking through a flat glass wall given in a world frame.

    :param R: (3, 3) rotation and ``T`` (3,) translation, metres, of the camera's pose
        ``X_cam = R @ X_world + T`` (camera frame OpenCV: x right, y down, z forward).
    :param normal_world: unit normal (3,) of the wall in the WORLD frame, pointing from the camera's
        side (air) into the water.
    :param offset_m: the wall's INNER glass surface, the one facing the camera, is the world plane
        ``{X_world : normal_world . X_world = offset_m}`` (metres); the outer (water-side) surface is
        ``glass_thickness_m`` farther along ``normal_world``.
    :returns: the port in the camera frame: normal ``R @ normal_world`` and interface distance
        ``d = offset_m + (R @ normal_world) . T``, the distance (m) from the centre of projection
        ``-R.T @ T`` to the inner surface along the normal (the normal renormalised against rounding
        only); glass thickness and indices as given.
    :raises HousingGeometryError: when ``R`` is not a rotation, ``normal_world`` not a unit vector,
        the camera is not on the air side of the wall (d < 0), or the wall is not in front of the
        camera (the camera-frame normal has n_z <= 0).
    """
    Rm = np.array(R, dtype=float)
    t = np.array(T, dtype=float).ravel()
    nw = np.array(normal_world, dtype=float).ravel()
    if Rm.shape != (3, 3) or not np.all(np.isfinite(Rm)) or np.abs(Rm @ Rm.T - np.eye(3)).max() > 1e-9 \
            or np.linalg.det(Rm) < 0:
        raise HousingGeometryError(f"R: expected a 3x3 rotation matrix (world -> camera), got {Rm.tolist()}")
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise HousingGeometryError(f"T: expected 3 finite numbers (metres), got {T!r}")
    if nw.shape != (3,) or not np.all(np.isfinite(nw)) or abs(float(np.linalg.norm(nw)) - 1.0) > UNIT_TOLERANCE:
        raise HousingGeometryError(f"normal_world: expected a unit vector (3,), got {normal_world!r}")
    offset = float(offset_m)
    if not np.isfinite(offset):
        raise HousingGeometryError(f"offset_m: expected a finite distance in metres, got {offset_m!r}")
    n_cam = Rm @ nw
    d = offset + float(n_cam @ t)
    if d < 0:
        raise HousingGeometryError(
            f"offset_m: the camera centre is {-d:.6g} m beyond the wall's inner surface, on the water side; "
            f"normal_world must point from the camera into the water")
    return FlatPort(normal=n_cam / np.linalg.norm(n_cam), interface_distance_m=d,
                    glass_thickness_m=glass_thickness_m, n_air=n_air, n_glass=n_glass, n_water=n_water)
