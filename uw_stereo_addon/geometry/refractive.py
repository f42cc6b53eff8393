"""Exact flat-port refractive camera: a :class:`PinholeCamera` behind a :class:`FlatPort`.

Back-projection (pixel -> ray in water) is closed form: undistort to a ray in air, intersect the
inner glass plane, refract (vector Snell's law), cross the glass, refract again.

Forward projection (point in water -> pixel) has no closed form in pixels, but the whole light path
lies in the plane of refraction (through the centre of projection, containing the port normal n and
the point). In that plane Snell's law says that beta = n_air sin(a_air) = n_glass sin(a_glass) =
n_water sin(a_water) is the same in every medium, and the radial distance from the normal axis that
the ray covers is::

    f = d tan(a_air) + t tan(a_glass) + L tan(a_water),    L = n.X - d - t  (depth beyond the glass)

which must equal the radial distance r of the point. We solve for u = tan of the ray angle in the
medium of LOWEST index n_min (air, normally). Each medium's run is then c n_min u / sqrt(n^2 +
(n^2 - n_min^2) u^2): linear in u for n = n_min, concave otherwise. So f(u) is increasing and
concave, f(0) = -r and f(u) <= u f'(0): Newton's iteration started at the paraxial guess
u_0 = r / f'(0) stays left of the root and climbs to it monotonically and quadratically, with no
overshoot to guard against (5-8 iterations). Agrawal et al. (CVPR 2012) reduce the same equation to
a degree-12 polynomial; this 1-D monotone solve is equivalent and vectorises better. The result is
exact to rounding: project(backproject(px)) reproduces px to ~1e-12 px.

Frames: everything is in the camera frame (OpenCV, metres); pixels are OpenCV (0, 0 = centre of the
top-left pixel).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..io.arrays import check_last_dim
from .camera import PinholeCamera
from .ports import FlatPort

_MAX_NEWTON = 100


class Rays(NamedTuple):
    """Rays in water, camera frame: ``origins`` (..., 3) m on the outer glass surface (the centre of
    projection when there is no port), unit ``directions`` (..., 3), and ``valid`` (...) False where
    the pixel has no ray (distortion not invertible, ray misses the port, total internal reflection);
    invalid entries are NaN."""

    origins: np.ndarray
    directions: np.ndarray
    valid: np.ndarray


class Projection(NamedTuple):
    """``pixels`` (..., 2) and ``valid`` (...). Pixels are NaN where the point cannot be imaged at all
    (inside or behind the port, beyond the critical angle, behind the camera); they are finite but
    ``valid`` is False where the point lies outside the field of view (outside the sensor, or so far
    off-axis that the distortion polynomial would fold it back onto the sensor)."""

    pixels: np.ndarray
    valid: np.ndarray


def refract(directions: np.ndarray, normal: np.ndarray, ratio: float):
    """Vector Snell's law at a plane with unit ``normal`` (pointing along the propagation).

    :param directions: unit incident directions (..., 3), with directions . normal > 0.
    :param ratio: n_incident / n_transmitted.
    :returns: (transmitted unit directions (..., 3), ok mask (...)); ok is False (and the direction
        NaN) on total internal reflection.
    """
    cos_i = directions @ normal
    sin2_t = ratio * ratio * (1.0 - cos_i * cos_i)
    ok = sin2_t <= 1.0
    cos_t = np.sqrt(np.where(ok, 1.0 - sin2_t, np.nan))
    out = ratio * directions + (cos_t - ratio * cos_i)[..., None] * normal
    return out, ok


@dataclass(frozen=True, kw_only=True, eq=False)
class RefractiveCamera:
    """A pinhole camera in a flat-port housing; ``port=None`` is a camera in air (no housing)."""

    pinhole: PinholeCamera
    port: FlatPort | None = None

    @property
    def image_size(self) -> tuple[int, int]:
        return self.pinhole.image_size

    def equals(self, other: "RefractiveCamera") -> bool:
        """Exact equality of every parameter."""
        if not isinstance(other, RefractiveCamera) or not self.pinhole.equals(other.pinhole):
            return False
        if self.port is None or other.port is None:
            return self.port is None and other.port is None
        return self.port.equals(other.port)

    # ------------------------------------------------------------------ pixel -> ray
    def backproject(self, pixels) -> Rays:
        """Pixels (..., 2) -> rays in water (see :class:`Rays`), camera frame, metres."""
        v = self.pinhole.backproject(pixels)
        valid = np.all(np.isfinite(v), axis=-1)
        if self.port is None:
            return Rays(np.where(valid[..., None], np.zeros_like(v), np.nan), v, valid)
        port = self.port
        n = port.normal
        cos_a = v @ n
        valid &= cos_a > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            p_inner = v * (port.interface_distance_m / cos_a)[..., None]
            v_glass, ok_g = refract(v, n, port.n_air / port.n_glass)
            p_outer = p_inner + v_glass * (port.glass_thickness_m / (v_glass @ n))[..., None]
            v_water, ok_w = refract(v_glass, n, port.n_glass / port.n_water)
        valid &= ok_g & ok_w
        nan = ~valid[..., None]
        return Rays(np.where(nan, np.nan, p_outer), np.where(nan, np.nan, v_water), valid)

    # ------------------------------------------------------------------ point -> pixel
    def air_directions(self, points_cam) -> np.ndarray:
        """Points in water (..., 3), camera frame, metres -> unit directions (..., 3) of the rays in
        air (inside the housing) that reach them; NaN where no ray can (see :class:`Projection`)."""
        P = check_last_dim(points_cam, 3, "points_cam")
        if self.port is None:
            with np.errstate(invalid="ignore"):
                return np.where((P[..., 2] > 0)[..., None], P / np.linalg.norm(P, axis=-1, keepdims=True),
                                np.nan)
        port = self.port
        n = port.normal
        d, t = port.interface_distance_m, port.glass_thickness_m
        na, ng, nw = port.n_air, port.n_glass, port.n_water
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

    def project(self, points_cam) -> Projection:
        """Points in water (..., 3), camera frame, metres -> :class:`Projection` (pixels, valid)."""
        v = self.air_directions(points_cam)
        px = self.pinhole.project(v)
        finite = np.all(np.isfinite(px), axis=-1)
        inside = self.pinhole.in_image(np.where(finite[..., None], px, -1.0)) & self.pinhole.in_view(v)
        return Projection(px, finite & inside)
