"""How far a flat port moves image points, and why a pinhole cannot absorb it at every distance.

For one refractive camera and a list of object distances this computes, over a grid of pixels
covering the whole image:

- ``shift_px``: the pixel displacement between the true (refractive) image of a point and the image
  the same camera would form in air (the in-air pinhole model used unchanged underwater);
- ``absorbed_px``: the reprojection error of the usual workaround, a pinhole whose focal length,
  principal point and Brown distortion (k1, k2, p1, p2, k3) are fitted to the underwater images at ONE
  reference distance, evaluated at every distance. It vanishes near the reference distance and
  grows away from it because a flat port is not a single-viewpoint camera.

Distances are depths along the port normal in the camera frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UWStereoError
from .camera import PinholeCamera
from .refractive import RefractiveCamera


@dataclass(frozen=True)
class RefractionRow:
    """One distance: mean and max over the pixel grid, in pixels."""

    distance_m: float
    shift_mean_px: float
    shift_max_px: float
    absorbed_mean_px: float
    absorbed_max_px: float


def points_at_depth(camera: RefractiveCamera, pixels: np.ndarray, depth_m: float) -> np.ndarray:
    """Points in water (..., 3), camera frame, on the rays of ``pixels`` (..., 2) at depth
    ``depth_m`` along the camera's :attr:`~.refractive.RefractiveCamera.axis` (a flat port's normal,
    else the optical axis)."""
    rays = camera.backproject(pixels)
    n = camera.axis
    s = (depth_m - rays.origins @ n) / (rays.directions @ n)
    return rays.origins + s[..., None] * rays.directions


def fit_absorbing_pinhole(camera: RefractiveCamera, depth_m: float, *, grid_step_px: float = 40.0) -> PinholeCamera:
    """The pinhole + Brown distortion (k1, k2, p1, p2, k3) that best reproduces the refractive images of points at
    ``depth_m`` (least squares in pixels over the whole image): refraction absorbed into distortion."""
    from scipy.optimize import least_squares

    px = camera.pinhole.pixel_grid(grid_step_px).reshape(-1, 2)
    X = points_at_depth(camera, px, depth_m)
    base = camera.pinhole
    w, h = base.image_size

    def make(p):
        return PinholeCamera(K=[[p[0], 0, p[2]], [0, p[1], p[3]], [0, 0, 1]], image_size=(w, h),
                             dist=p[4:9])

    def residuals(p):
        return (make(p).project(X) - px).ravel()

    n_w = camera.port.n_water / camera.port.n_air if camera.port is not None else 1.0
    p0 = [base.fx * n_w, base.fy * n_w, base.cx, base.cy, 0.0, 0.0, 0.0, 0.0, 0.0]
    sol = least_squares(residuals, p0, x_scale=[base.fx, base.fy, w / 4, h / 4, 0.1, 0.1, 0.01, 0.01, 0.1], method="lm")
    return make(sol.x)


def refraction_table(camera: RefractiveCamera, distances_m, *, reference_m: float = 1.5,
                     grid_step_px: float = 40.0) -> list[RefractionRow]:
    """Rows of :class:`RefractionRow` for each distance (see the module docstring)."""
    if camera.port is None:
        raise UWStereoError("this camera has no housing: there is no refraction to tabulate")
    nearest = camera.water_depth_m
    for name, value in [("reference distance", reference_m)] + [("distance", d) for d in distances_m]:
        if not float(value) > nearest:
            raise UWStereoError(f"{name} {float(value):g} m is not beyond the port's outer glass surface "
                                f"({nearest * 1e3:.1f} mm from the lens): give distances in the water")
    px = camera.pinhole.pixel_grid(grid_step_px).reshape(-1, 2)
    absorbing = fit_absorbing_pinhole(camera, reference_m, grid_step_px=grid_step_px)
    rows = []
    for dist in distances_m:
        X = points_at_depth(camera, px, float(dist))
        shift = np.linalg.norm(camera.pinhole.project(X) - px, axis=-1)
        absorbed = np.linalg.norm(absorbing.project(X) - px, axis=-1)
        rows.append(RefractionRow(float(dist), float(np.nanmean(shift)), float(np.nanmax(shift)),
                                  float(np.nanmean(absorbed)), float(np.nanmax(absorbed))))
    return rows


def format_table(rows: list[RefractionRow], *, reference_m: float) -> str:
    """A markdown table of :func:`refraction_table` rows."""
    lines = [
        f"| distance (m) | refraction vs in-air pinhole: mean / max (px) "
        f"| pinhole fitted underwater at {reference_m:g} m: mean / max (px) |",
        "|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r.distance_m:.2f} | {r.shift_mean_px:.1f} / {r.shift_max_px:.1f} "
                     f"| {r.absorbed_mean_px:.3f} / {r.absorbed_max_px:.3f} |")
    return "\n".join(lines)


def round_trip_px(camera: RefractiveCamera, depths_m=(0.2, 1.0, 5.0, 20.0), *, grid_step_px: float = 10.0) -> float:
    """Worst |project(backproject(px)) - px| (px) of the exact model over a grid of pixels every
    ``grid_step_px`` covering the whole image, for points at each of ``depths_m`` (m along the port
    normal, camera frame); depths not beyond the port's outer glass surface are skipped. A check of
    the model's own consistency (about 1e-9 px for a sound camera)."""
    px = camera.pinhole.pixel_grid(grid_step_px).reshape(-1, 2)
    worst = 0.0
    for depth in depths_m:
        if depth <= camera.water_depth_m:
            continue
        back = camera.project(points_at_depth(camera, px, depth)).pixels
        worst = max(worst, float(np.nanmax(np.abs(back - px))))
    return worst


def rig_table_lines(rig, distances_m, *, reference_m: float = 1.5, grid_step_px: float = 40.0):
    """The :func:`format_table` of each camera of ``rig`` (a :class:`StereoRig`), left then right, as
    lines of text: for each camera a blank line, a heading, then its table (a camera without a housing
    says so instead). Distances and ``reference_m`` in metres as in :func:`refraction_table`,
    ``grid_step_px`` its pixel grid. A generator: each table is computed when its turn comes, so a
    caller printing the lines shows the left camera's before the right one's is worked out (or
    refused by :func:`refraction_table`)."""
    for name, cam in (("left", rig.left), ("right", rig.right)):
        yield ""
        if cam.port is None:
            yield f"{name} camera: no housing, no refraction."
            continue
        yield f"{name} camera: image displacement by the port, over the whole image (grid every {grid_step_px:g} px)"
        yield format_table(refraction_table(cam, distances_m, reference_m=reference_m, grid_step_px=grid_step_px),
                           reference_m=reference_m)
