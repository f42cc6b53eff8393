"""Brute-force reference for the forward projection: Fermat's principle, one point at a time.

Independent of the ports' own solvers (no plane-of-refraction reduction, no Snell's law): the light
path from the centre of projection O through a point A on the inner glass surface and B on the outer
one to the object point P is the one that makes the optical path length

    OPL(A, B) = n_air |A - O| + n_glass |B - A| + n_water |P - B|

stationary. A and B each move on their surface (a plane for a flat port, a sphere for a dome), in
2 coordinates of a chart around the straight line O-P; the stationary point is a root of the
tangential part of the analytic gradient, found with scipy. The pixel is the pinhole image of A.

Used by the tests and the throughput benchmark; far too slow for real work (about a millisecond a
point).
"""

from __future__ import annotations

import numpy as np

from ..errors import UWStereoError
from ..io.arrays import check_last_dim
from .dome import DomePort, sphere_exit
from .refractive import RefractiveCamera


def _tangent_basis(n: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) orthogonal to ``n`` and to each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(n, e1)])


class _Plane:
    """The plane {X : n.X = distance}, charted by X = distance n + x @ E."""

    def __init__(self, n, distance, towards):
        self.n, self.distance = n, distance
        self.E = _tangent_basis(n)
        self.base = towards * (distance / (towards @ n))  # where the line O-P crosses the plane

    def point(self, x):
        return self.base + x @ self.E

    def normal(self, _point):
        return self.n


class _Sphere:
    """The sphere |X - c| = radius, charted around the point where the line O-P leaves it."""

    def __init__(self, c, radius, towards):
        self.c, self.radius = c, radius
        start = sphere_exit(towards / np.linalg.norm(towards), c, radius)
        self.u0 = (start - c) / radius
        self.E = _tangent_basis(self.u0)

    def point(self, x):
        m = self.u0 + x @ self.E
        return self.c + self.radius * m / np.linalg.norm(m)

    def normal(self, point):
        return (point - self.c) / self.radius


def _surfaces(camera: RefractiveCamera, P: np.ndarray):
    port = camera.port
    if port is None or port.glass_thickness_m <= 0:
        raise UWStereoError("the Fermat reference needs a port with glass of thickness t > 0")
    if isinstance(port, DomePort):
        return [_Sphere(port.centre_m, port.inner_radius_m, P), _Sphere(port.centre_m, port.outer_radius_m, P)]
    if port.interface_distance_m <= 0:
        raise UWStereoError("the Fermat reference needs a flat port with d > 0")
    return [_Plane(port.normal, port.interface_distance_m, P), _Plane(port.normal, port.outer_distance_m, P)]


def fermat_air_direction(camera: RefractiveCamera, point_cam) -> np.ndarray:
    """Unit direction (3,) in air of the ray that reaches ``point_cam`` (3,) (camera frame, m)."""
    from scipy.optimize import root

    P = np.asarray(point_cam, dtype=float)
    port = camera.port
    surfaces = _surfaces(camera, P)
    indices = (port.n_air, port.n_glass, port.n_water)

    def path(x):
        return [np.zeros(3), surfaces[0].point(x[:2]), surfaces[1].point(x[2:]), P]

    def gradient(x):
        Q = path(x)
        out = []
        for k, surface in enumerate(surfaces, start=1):
            before, after = Q[k] - Q[k - 1], Q[k + 1] - Q[k]
            g = indices[k - 1] * before / np.linalg.norm(before) - indices[k] * after / np.linalg.norm(after)
            n = surface.normal(Q[k])
            out.append(surface.E @ (g - (g @ n) * n))
        return np.concatenate(out)

    sol = root(gradient, np.zeros(4), method="hybr", options={"xtol": 1e-15})
    if not sol.success and np.abs(gradient(sol.x)).max() > 1e-12:
        raise UWStereoError(f"Fermat reference did not converge for point {P.tolist()}: {sol.message}")
    A = path(sol.x)[1]
    return A / np.linalg.norm(A)


def fermat_project(camera: RefractiveCamera, points_cam) -> np.ndarray:
    """Pixels (N, 2) of points (N, 3) in water by :func:`fermat_air_direction`, one at a time."""
    P = check_last_dim(points_cam, 3, "points_cam").reshape(-1, 3)
    dirs = np.array([fermat_air_direction(camera, p) for p in P])
    return camera.pinhole.project(dirs)
