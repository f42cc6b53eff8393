"""Dome-port housing geometry: a spherical glass (or acrylic) shell in front of the lens.

In the camera frame (OpenCV, metres), with the quantities of COLMAP's refractive DOMEPORT model
(Cx, Cy, Cz, int_radius, int_thick, na, ng, nw):

- ``centre_m``: the dome's centre of curvature (3,) in the camera frame: the DECENTRING of the
  dome from the centre of projection (0 for a perfectly centred dome, typically up to a few mm;
  negative z when the lens sits in front of the centre);
- ``inner_radius_m``: radius R1 of the inner glass surface; ``glass_thickness_m``: the shell's
  thickness t (outer radius R2 = R1 + t);
- ``n_air``, ``n_glass``, ``n_water``: indices inside the housing, of the glass and outside (1.0
  for a dome in air).

The centre of projection must lie inside the inner sphere. A centred dome does not bend any ray
(every ray meets both surfaces along their normal); a decentred one does, and the camera is then no
longer a single-viewpoint camera. The shell is modelled as a whole sphere: rays are assumed to leave
through the dome, not through the housing's body behind its rim.

Back-projection (:meth:`DomePort.trace`) is closed form: ray-sphere intersections and Snell's law at
the two spherical surfaces. Forward projection (:meth:`DomePort.air_directions`): the light path lies
in the plane through the centre of projection O, the dome centre C and the point P (every surface
normal on the path lies in it, since the normals pass through C). In that plane the ray leaving O at
angle theta from the direction O->P is traced in 2-D, and theta is found where the traced water ray
passes through P: a 1-D Newton solve of the signed distance of P from that ray, started at theta = 0
(exact for a centred dome) and converging in 3-5 steps for real decentrings.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import HousingGeometryError
from ..io.arrays import check_last_dim
from .ports import check_distances, check_indices
from .snell import Rays, invalid_to_nan, refract

_MAX_NEWTON = 30
_CHUNK = 1 << 15  # points per block of the forward solve: its arrays stay in the CPU cache


@dataclass(frozen=True, kw_only=True, eq=False)
class DomePort:
    """A spherical dome port in the camera frame (see the module docstring for every field)."""

    centre_m: np.ndarray
    inner_radius_m: float
    glass_thickness_m: float
    n_air: float = 1.0
    n_glass: float = 1.49
    n_water: float = 1.333

    kind = "dome"
    #: What a calibration estimates of a dome: its decentring, the centre (m, camera frame).
    FREE = ("centre_x_m", "centre_y_m", "centre_z_m")

    def free_values(self) -> np.ndarray:
        """The values (3,) of :attr:`FREE`."""
        return np.array(self.centre_m)

    def with_free(self, values) -> "DomePort":
        """The same dome with its centre set to ``values`` (m)."""
        return replace(self, centre_m=np.array(values, dtype=float))

    def __post_init__(self):
        c = np.array(self.centre_m, dtype=float).ravel()
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise HousingGeometryError(f"centre_m: expected 3 finite numbers (m, camera frame), got {self.centre_m!r}")
        check_distances(self, ("inner_radius_m", "glass_thickness_m"))
        if self.inner_radius_m <= 0:
            raise HousingGeometryError(f"inner_radius_m: a dome's inner radius must be > 0 m, got {self.inner_radius_m}")
        if np.linalg.norm(c) >= self.inner_radius_m:
            raise HousingGeometryError(
                f"centre_m: the dome centre is {np.linalg.norm(c) * 1e3:.3g} mm from the centre of projection, "
                f"not less than the inner radius {self.inner_radius_m * 1e3:.3g} mm: the lens would be outside "
                f"the dome (is the decentring in metres?)")
        check_indices(self)
        c.setflags(write=False)
        object.__setattr__(self, "centre_m", c)

    @property
    def clearance_m(self) -> float:
        """Distance (m) from the centre of projection to the nearest point of the inner glass."""
        return self.inner_radius_m - float(np.linalg.norm(self.centre_m))

    @property
    def outer_radius_m(self) -> float:
        """Radius of the outer glass surface, m."""
        return self.inner_radius_m + self.glass_thickness_m

    def equals(self, other) -> bool:
        """Exact equality of every parameter."""
        return isinstance(other, DomePort) and np.array_equal(self.centre_m, other.centre_m) and all(
            getattr(self, k) == getattr(other, k)
            for k in ("inner_radius_m", "glass_thickness_m", "n_air", "n_glass", "n_water"))

    @property
    def axis(self) -> np.ndarray:
        """The direction (3,) along which depths are measured: the optical axis."""
        return np.array([0.0, 0.0, 1.0])

    @property
    def water_depth_m(self) -> float:
        """Points deeper than this along the optical axis (m) are outside the dome."""
        return float(self.centre_m[2] + self.outer_radius_m)

    def in_water(self, points_cam) -> np.ndarray:
        """True where points (..., 3), camera frame, m, are in front of the camera and outside the
        outer glass sphere."""
        P = check_last_dim(points_cam, 3, "points_cam")
        return (P[..., 2] > 0) & (np.linalg.norm(P - self.centre_m, axis=-1) > self.outer_radius_m)

    def estimate_text(self, parameters: dict, prefix: str, truth: "DomePort | None" = None) -> str:
        """The calibrated decentring with 1 sigma from a calibration's ``parameters`` ({name: (value,
        sigma)}, names ``<prefix>.centre_x_m`` ..), mm, and the truth where given."""
        values = [parameters[f"{prefix}.{k}"] for k in self.FREE]
        text = ("centre (" + ", ".join(f"{v * 1e3:.2f}" for v, _ in values) + ") +- ("
                + ", ".join(f"{s * 1e3:.2f}" for _, s in values) + ") mm")
        if truth is not None:
            text += " (true (" + ", ".join(f"{v * 1e3:.2f}" for v in truth.centre_m) + ") mm)"
        return text

    def describe(self) -> str:
        """The port in one line for a user (mm)."""
        cx, cy, cz = self.centre_m * 1e3
        return (f"dome port R={self.inner_radius_m * 1e3:.2f} mm, t={self.glass_thickness_m * 1e3:.2f} mm, "
                f"decentring ({cx:.2f}, {cy:.2f}, {cz:.2f}) mm, n_glass={self.n_glass:.4f}, "
                f"n_water={self.n_water:.4f}")

    def to_dict(self) -> dict:
        """The rig file's ``port`` block (docs/file-formats.md)."""
        return {"type": self.kind, "centre_m": self.centre_m.tolist(), "inner_radius_m": self.inner_radius_m,
                "glass_thickness_m": self.glass_thickness_m, "n_air": self.n_air, "n_glass": self.n_glass,
                "n_water": self.n_water}

    # ------------------------------------------------------------------ rays in air -> rays in water
    def trace(self, directions) -> Rays:
        """Unit directions (..., 3) of rays leaving the centre of projection (camera frame) -> the
        rays outside the dome (:class:`Rays`), starting on the outer sphere."""
        v = np.asarray(directions, dtype=float)
        c, r1, r2 = self.centre_m, self.inner_radius_m, self.outer_radius_m
        valid = np.all(np.isfinite(v), axis=-1)
        with np.errstate(invalid="ignore"):
            a = sphere_exit(v, c, r1)  # on the inner sphere (O is inside)
            n_a = (a - c) / r1
            g, ok_g = refract(v, n_a, self.n_air / self.n_glass)
            qg = np.einsum("...i,...i->...", a - c, g)
            b = a + g * (np.sqrt(qg * qg + r2 * r2 - r1 * r1) - qg)[..., None]
            w, ok_w = refract(g, (b - c) / r2, self.n_glass / self.n_water)
        return invalid_to_nan(Rays(b, w, valid & ok_g & ok_w))

    # ------------------------------------------------------------------ points in water -> rays in air
    def air_directions(self, points_cam) -> np.ndarray:
        """Points outside the dome (..., 3), camera frame, m -> unit directions (..., 3) of the rays in
        air (inside the housing) that reach them, by the in-plane Newton solve of the module
        docstring; NaN where no ray can (inside the dome, total internal reflection)."""
        P = check_last_dim(points_cam, 3, "points_cam")
        flat = P.reshape(-1, 3)
        out = np.empty_like(flat)
        for start in range(0, len(flat), _CHUNK):
            out[start:start + _CHUNK] = self._air_directions_block(flat[start:start + _CHUNK])
        return out.reshape(P.shape)

    def _plane_path(self, theta, c1, c2, rho):
        """The 2-D path in the plane of refraction (x towards P, y towards the dome centre's side) of
        the ray leaving O at angle ``theta``: the signed distance of P = (rho, 0) from the ray outside
        (positive when P lies to its left), NaN on total internal reflection."""
        r1, r2 = self.inner_radius_m, self.outer_radius_m
        dx, dy = np.cos(theta), np.sin(theta)
        vc = dx * c1 + dy * c2
        s = vc + np.sqrt(vc * vc - (c1 * c1 + c2 * c2) + r1 * r1)
        ax, ay = s * dx, s * dy
        nx, ny = (ax - c1) / r1, (ay - c2) / r1
        gx, gy = _refract_2d(dx, dy, nx, ny, self.n_air / self.n_glass)
        qg = r1 * (nx * gx + ny * gy)
        s2 = np.sqrt(qg * qg + r2 * r2 - r1 * r1) - qg
        bx, by = ax + s2 * gx, ay + s2 * gy
        wx, wy = _refract_2d(gx, gy, (bx - c1) / r2, (by - c2) / r2, self.n_glass / self.n_water)
        return wx * (0.0 - by) - wy * (rho - bx), wx * (rho - bx) + wy * (0.0 - by)

    def _air_directions_block(self, P: np.ndarray) -> np.ndarray:
        c = self.centre_m
        rho = np.linalg.norm(P, axis=-1)
        reachable = np.isfinite(rho) & (np.linalg.norm(P - c, axis=-1) > self.outer_radius_m)
        rho = np.where(reachable, rho, 1.0)
        e1 = np.where(reachable[:, None], P, [0.0, 0.0, 1.0]) / rho[:, None]
        c1 = e1 @ c
        perp = c - c1[:, None] * e1
        c2 = np.linalg.norm(perp, axis=-1)
        # where C lies on the line O-P the ray along it is not bent: any in-plane direction will do
        helper = np.where((np.abs(e1[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        other = np.cross(e1, helper)
        centred = c2 <= 1e-15 * self.inner_radius_m
        e2 = np.where(centred[:, None], other / np.linalg.norm(other, axis=-1, keepdims=True),
                      perp / np.where(centred, 1.0, c2)[:, None])
        theta = np.zeros(len(P))
        idx = np.flatnonzero(reachable & ~centred)
        h = 1e-7
        with np.errstate(invalid="ignore"):
            for _ in range(_MAX_NEWTON):
                if idx.size == 0:
                    break
                t, a, b, r = theta[idx], c1[idx], c2[idx], rho[idx]
                f0, _ = self._plane_path(t, a, b, r)
                f1, _ = self._plane_path(t + h, a, b, r)
                step = np.clip(-f0 * h / (f1 - f0), -0.1, 0.1)
                bad = ~np.isfinite(step)
                theta[idx] = np.where(bad, np.nan, t + step)
                idx = idx[~bad & (np.abs(step) > 1e-15)]
            miss, ahead = self._plane_path(theta, c1, c2, rho)
        # the traced ray must pass through the point (to 0.1 nm per m) and reach it going forwards
        reachable &= np.isfinite(theta) & (ahead > 0) & (np.abs(miss) <= 1e-10 * (1.0 + rho))
        v = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
        return np.where(reachable[:, None], v, np.nan)


def sphere_exit(directions, centre, radius) -> np.ndarray:
    """Where rays from the origin (inside the sphere) along unit ``directions`` (..., 3) leave the
    sphere of ``centre`` (3,) and ``radius`` (m): points (..., 3)."""
    c = np.asarray(centre, dtype=float)
    vc = directions @ c
    return directions * (vc + np.sqrt(vc * vc - c @ c + radius * radius))[..., None]


def _refract_2d(dx, dy, nx, ny, ratio):
    """Snell's law in the plane: unit direction (dx, dy) through a surface of unit normal (nx, ny)
    (along the propagation), n_incident / n_transmitted = ``ratio``; NaN on total internal reflection."""
    cos_i = dx * nx + dy * ny
    cos_t = np.sqrt(1.0 - ratio * ratio * (1.0 - cos_i * cos_i))
    k = cos_t - ratio * cos_i
    return ratio * dx + k * nx, ratio * dy + k * ny
