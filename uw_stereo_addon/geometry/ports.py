"""Flat-port housing geometry and the refractive index of water.

A flat port is a plane-parallel glass slab in front of the lens. In the camera frame (OpenCV,
metres) it is described by (the quantities and order of COLMAP's refractive FLATPORT model
Nx, Ny, Nz, int_dist, int_thick, na, ng, nw):

- ``normal``: unit normal of the glass, pointing from the camera out into the water (n_z > 0);
- ``interface_distance_m``: distance d from the centre of projection to the INNER glass surface,
  measured along the normal (the inner surface is the plane {X : n.X = d});
- ``glass_thickness_m``: thickness t of the glass (outer surface {X : n.X = d + t});
- ``n_air``, ``n_glass``, ``n_water``: refractive indices inside the housing, of the glass and of
  the water.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import HousingGeometryError

#: Tolerance on |normal| - 1; normals are never silently renormalised.
UNIT_TOLERANCE = 1e-9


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
        for name in ("interface_distance_m", "glass_thickness_m"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise HousingGeometryError(f"{name}: must be a finite distance >= 0 in metres, got {v}")
            object.__setattr__(self, name, v)
        for name in ("n_air", "n_glass", "n_water"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 1.0:
                raise HousingGeometryError(f"{name}: a refractive index must be finite and >= 1, got {v}")
            object.__setattr__(self, name, v)
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)

    @property
    def tilt_deg(self) -> float:
        """Angle between the port normal and the optical axis, degrees."""
        return float(np.degrees(np.arccos(np.clip(self.normal[2], -1.0, 1.0))))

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
