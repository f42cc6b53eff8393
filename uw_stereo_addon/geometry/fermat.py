"""Brute-force reference for the forward projection: Fermat's principle, one point at a time.

Independent of :mod:`.refractive` (no plane-of-refraction reduction, no Snell's law): the light
path from the centre of projection O through a point A on the inner glass plane and B on the outer
one to the object point P is the one that makes the optical path length

    OPL(A, B) = n_air |A - O| + n_glass |B - A| + n_water |P - B|

stationary. OPL is convex in (A, B) (a sum of norms of affine maps), so its only stationary point is
its minimum; we find it with scipy (a root of the analytic gradient, in the 2 + 2 in-plane
coordinates of A and B, started on the straight line O-P). The pixel is the pinhole image of A.

Used by the tests and the throughput benchmark; far too slow for real work (about a millisecond a
point).
"""

from __future__ import annotations

import numpy as np

from ..errors import UWStereoError
from ..io.arrays import check_last_dim
from .refractive import RefractiveCamera


def _plane_basis(n: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) orthogonal to ``n`` and to each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(n, e1)])


def fermat_air_direction(camera: RefractiveCamera, point_cam) -> np.ndarray:
    """Unit direction (3,) in air of the ray that reaches ``point_cam`` (3,) (camera frame, m)."""
    from scipy.optimize import root

    port = camera.port
    if port is None or port.interface_distance_m <= 0 or port.glass_thickness_m <= 0:
        raise UWStereoError("the Fermat reference needs a port with d > 0 and t > 0")
    P = np.asarray(point_cam, dtype=float)
    n, E = port.normal, _plane_basis(port.normal)
    d, dt = port.interface_distance_m, port.outer_distance_m
    na, ng, nw = port.n_air, port.n_glass, port.n_water

    def points(x):
        return d * n + x[:2] @ E, dt * n + x[2:] @ E

    def gradient(x):
        A, B = points(x)
        ua, ug, uw = A / np.linalg.norm(A), (B - A) / np.linalg.norm(B - A), (P - B) / np.linalg.norm(P - B)
        return np.concatenate([E @ (na * ua - ng * ug), E @ (ng * ug - nw * uw)])

    z = P @ n
    x0 = np.concatenate([E @ P * (d / z), E @ P * (dt / z)])
    sol = root(gradient, x0, method="hybr", options={"xtol": 1e-15})
    if not sol.success and np.abs(gradient(sol.x)).max() > 1e-12:
        raise UWStereoError(f"Fermat reference did not converge for point {P.tolist()}: {sol.message}")
    A, _ = points(sol.x)
    return A / np.linalg.norm(A)


def fermat_project(camera: RefractiveCamera, points_cam) -> np.ndarray:
    """Pixels (N, 2) of points (N, 3) in water by :func:`fermat_air_direction`, one at a time."""
    P = check_last_dim(points_cam, 3, "points_cam").reshape(-1, 3)
    dirs = np.array([fermat_air_direction(camera, p) for p in P])
    return camera.pinhole.project(dirs)
