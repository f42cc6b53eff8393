"""What a viewer shows of the planner's volume (:func:`precision.predict_volume`): planes of the grid
as quads over where a quantity is defined, a colour ramp with its legend values, and a one-line
summary. Pure numpy; the Blender layer (operators/plan_ops.py) only writes these arrays into meshes.

Frames and units: every position is in the rig frame (the left camera's, OpenCV: x right, y down,
z forward), metres; every value is a 1-sigma in millimetres.

SYNOPSIS::

    prediction = predict_volume(rig, grid)
    field, title, share = shown_field(prediction, "length_worst")
    for s in plan_slices(rig, grid, prediction.fields[field], ranges_m=(1.0, 2.0)):
        s.vertices, s.faces, s.face_values      # (V, 3) m, (F, 4) vertex indices, (F,) mm
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValueRangeError
from ..geometry.rig import StereoRig
from .precision import Grid, VolumePrediction

#: the quantities a viewer can show: name -> title ({length} is the predicted length, e.g. "500 mm")
QUANTITIES = {
    "length_worst": "{length} length sigma, worst orientation",
    "length_mean": "{length} length sigma, mean over orientations",
    "depth": "depth sigma",
    "lateral": "lateral sigma",
}
AXES = "xyz"

# viridis (matplotlib's, sRGB) at 0, 1/4, 1/2, 3/4, 1: dark blue-violet for the smallest sigma, yellow for the largest
_RAMP_SRGB = np.array([[0.267, 0.005, 0.329], [0.229, 0.322, 0.546], [0.128, 0.567, 0.551],
                       [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]])


def shown_field(prediction: VolumePrediction, quantity: str) -> tuple[str, str, str]:
    """(field name, title, share) of ``quantity`` (a key of :data:`QUANTITIES`) in ``prediction``:
    the ``_total_mm`` field (pixels + calibration) where the rig carries a calibration covariance,
    the ``_pixels_mm`` one otherwise; ``share`` says which. Raises ValueRangeError for an unknown
    quantity or a field with no finite value (no grid point seen by both cameras)."""
    if quantity not in QUANTITIES:
        raise ValueRangeError(f"quantity: expected one of {', '.join(QUANTITIES)}, got {quantity!r}")
    total = f"{quantity}_total_mm"
    if total in prediction.fields:
        field, share = total, "pixels + calibration"
    else:
        field, share = f"{quantity}_pixels_mm", "pixels only"
    if not np.isfinite(prediction.fields[field]).any():
        spans = ", ".join(f"{a} {lo:g} to {hi:g}" for a, (lo, hi) in zip(AXES, (prediction.grid.x_m, prediction.grid.y_m,
                                                                               prediction.grid.z_m)))
        raise ValueRangeError(f"no point of the grid ({spans} m) is seen by both cameras (for a length: with the "
                              f"whole length around it): move the ranges to where the cameras look")
    title = QUANTITIES[quantity].format(length=f"{prediction.length_m * 1e3:g} mm")
    return field, title, share


def nearest_plane(grid: Grid, axis: int, position_m: float) -> int:
    """Index of the grid plane across ``axis`` (0 x, 1 y, 2 z) nearest ``position_m`` (rig frame, m);
    ValueRangeError where the position is outside the grid's range on that axis."""
    lo, hi = getattr(grid, f"{AXES[axis]}_m")
    if not lo <= position_m <= hi:
        raise ValueRangeError(f"grid {AXES[axis]}: the range {lo:g} to {hi:g} m does not hold the slice at "
                              f"{AXES[axis]} = {position_m:.3f} m; widen it")
    return int(np.argmin(np.abs(grid.axes()[axis] - position_m)))


@dataclass(frozen=True)
class Slice:
    """One grid plane of a field, as quads over where the field is finite.

    - ``label``: what the plane is ("horizontal", "vertical", "range 1.5 m");
    - ``axis``, ``index``, ``position_m``: the plane is grid index ``index`` across ``axis`` (0 x,
      1 y, 2 z), at that coordinate (rig frame, m);
    - ``vertices`` (V, 3) m, rig frame: grid points of the plane, each a corner of a quad;
    - ``grid_indices`` (V, 3) int: each vertex's (ix, iy, iz) in the grid;
    - ``faces`` (F, 4) vertex indices: a quad wherever its four grid corners are all finite;
    - ``vertex_values`` (V,) mm: the field at the vertices (the prediction itself);
    - ``face_values`` (F,) mm: the mean of each quad's four corners (what a face is coloured by).
    """

    label: str
    axis: int
    index: int
    position_m: float
    vertices: np.ndarray
    grid_indices: np.ndarray
    faces: np.ndarray
    vertex_values: np.ndarray
    face_values: np.ndarray


def grid_slice(grid: Grid, values: np.ndarray, axis: int, index: int, label: str = "") -> Slice:
    """The plane ``index`` across ``axis`` of ``values`` (the grid's shape, NaN where undefined) as a
    :class:`Slice`; a slice with no finite quad has no vertices and no faces."""
    values = np.asarray(values, dtype=float)
    if values.shape != tuple(grid.shape):
        raise ValueRangeError(f"values: expected the grid's shape {tuple(grid.shape)}, got {values.shape}")
    if not 0 <= index < grid.shape[axis]:
        raise ValueRangeError(f"index: expected 0 to {grid.shape[axis] - 1} across {AXES[axis]}, got {index}")
    plane = np.take(values, index, axis=axis)  # (na, nb): the other two axes, in order
    a_axis, b_axis = [k for k in range(3) if k != axis]
    finite = np.isfinite(plane)
    quad = finite[:-1, :-1] & finite[1:, :-1] & finite[1:, 1:] & finite[:-1, 1:]
    ia, ib = np.nonzero(quad)
    corners = np.stack([np.stack([ia, ib], -1), np.stack([ia + 1, ib], -1), np.stack([ia + 1, ib + 1], -1),
                        np.stack([ia, ib + 1], -1)], axis=1)  # (F, 4, 2) plane indices, around each quad
    used = np.zeros(plane.shape, dtype=bool)
    used[corners[..., 0], corners[..., 1]] = True
    va, vb = np.nonzero(used)
    number = np.full(plane.shape, -1)
    number[va, vb] = np.arange(len(va))
    grid_indices = np.empty((len(va), 3), dtype=int)
    grid_indices[:, axis], grid_indices[:, a_axis], grid_indices[:, b_axis] = index, va, vb
    axes = grid.axes()
    vertices = np.stack([axes[k][grid_indices[:, k]] for k in range(3)], axis=-1)
    faces = number[corners[..., 0], corners[..., 1]]
    vertex_values = plane[va, vb]
    return Slice(label=label, axis=axis, index=index, position_m=float(axes[axis][index]), vertices=vertices,
                 grid_indices=grid_indices, faces=faces, vertex_values=vertex_values,
                 face_values=vertex_values[faces].mean(axis=1))


def plan_slices(rig: StereoRig, grid: Grid, values: np.ndarray, *, ranges_m=()) -> list[Slice]:
    """The planner's standard slices of ``values`` (the grid's shape): the horizontal plane through
    the cameras' height (y of the middle of the two centres), the vertical one through the rig's
    mid-line (x of that middle) and one across z at each of ``ranges_m`` (m), each the grid plane
    nearest the position (:func:`nearest_plane`)."""
    centre = rig.left_from_right(np.zeros(3)) / 2  # the middle of the two centres (the left one is the origin)
    planes = [("horizontal", 1, centre[1]), ("vertical", 0, centre[0])]
    planes += [(f"range {r:g} m", 2, float(r)) for r in ranges_m]
    return [grid_slice(grid, values, axis, nearest_plane(grid, axis, position), label)
            for label, axis, position in planes]


def ramp_colours(values, lo: float, hi: float) -> np.ndarray:
    """(..., 4) linear-light RGBA (Blender's float colours) of ``values`` (mm) on a logarithmic
    viridis ramp from ``lo`` (dark blue-violet) to ``hi`` (yellow), clipped at both ends; a sigma
    spans decades over a working volume, so equal colour steps are equal ratios."""
    if not (0 < lo <= hi and np.isfinite(hi)):
        raise ValueRangeError(f"colour ramp: expected 0 < low <= high mm, got {lo}, {hi}")
    v = np.asarray(values, dtype=float)
    t = np.clip(np.log(v / lo) / np.log(hi / lo), 0.0, 1.0) if hi > lo else np.full(v.shape, 0.5)
    stops = np.linspace(0.0, 1.0, len(_RAMP_SRGB))
    srgb = np.stack([np.interp(t, stops, _RAMP_SRGB[:, c]) for c in range(3)], axis=-1)
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)  # the sRGB transfer curve
    return np.concatenate([linear, np.ones(v.shape + (1,))], axis=-1)


def legend_values(lo: float, hi: float, count: int = 6) -> np.ndarray:
    """(count,) mm: the legend's values from ``lo`` to ``hi``, equal steps on the ramp's
    (logarithmic) scale, both ends exact."""
    if count < 2:
        raise ValueRangeError(f"legend: expected at least 2 values, got {count}")
    values = np.geomspace(lo, hi, count)
    values[0], values[-1] = lo, hi
    return values


def summary(prediction: VolumePrediction, field: str, title: str, share: str) -> str:
    """One line on the whole volume: the z span of the overlap and the range of ``field``, e.g.
    "overlap z 0.50-4.00 m; 500 mm length sigma, worst orientation: 0.38-17.8 mm (pixels only)"."""
    z = prediction.grid.axes()[2][np.nonzero(prediction.overlap)[2]]
    values = prediction.fields[field]
    return (f"overlap z {z.min():.2f}-{z.max():.2f} m; {title}: {np.nanmin(values):.3g}-{np.nanmax(values):.3g} mm "
            f"({share})")


@dataclass(frozen=True)
class Legend:
    """A colour bar beside the grid, in the horizontal slice's plane (rig frame, m), low values at the
    near end (small z), with its labels.

    - ``vertices`` (4 n, 3), ``faces`` (n, 4): the n swatches, side by side along z;
    - ``values`` (n,) mm: each swatch's value (:func:`legend_values`), ``labels``: their texts;
    - ``label_positions`` (n, 3): where each label starts (left end, vertical centre);
    - ``title``, ``title_position`` (3,): the quantity's name, beyond the far end of the bar;
    - ``text_rotation`` (3, 3): rig frame from a text's frame (its x along rig x, its up along rig
      z, facing up in the rig, -y); ``text_size_m``: the height of a line of text.
    """

    vertices: np.ndarray
    faces: np.ndarray
    values: np.ndarray
    labels: list
    label_positions: np.ndarray
    title: str
    title_position: np.ndarray
    text_rotation: np.ndarray
    text_size_m: float


def legend(grid: Grid, lo: float, hi: float, title: str, *, plane_y_m: float, count: int = 6) -> Legend:
    """The :class:`Legend` of values ``lo`` to ``hi`` mm (labels to 3 significant digits): a bar as
    long as the grid's z range, just beyond its high x, at ``plane_y_m``."""
    values = legend_values(lo, hi, count)
    (x_lo, x_hi), (z_lo, z_hi) = grid.x_m, grid.z_m
    step = (z_hi - z_lo) / count
    width = 0.04 * max(x_hi - x_lo, z_hi - z_lo)
    x0 = x_hi + width
    z = z_lo + step * np.arange(count + 1)
    corners = [(x0, z[:-1]), (x0 + width, z[:-1]), (x0 + width, z[1:]), (x0, z[1:])]
    vertices = np.stack([np.stack([np.full(count, x), np.full(count, plane_y_m), zz], -1) for x, zz in corners],
                        axis=1).reshape(-1, 3)  # swatch by swatch, corners in order around it
    faces = np.arange(4 * count).reshape(count, 4)
    label_positions = np.stack([np.full(count, x0 + 1.5 * width), np.full(count, plane_y_m), z[:-1] + step / 2], -1)
    return Legend(vertices=vertices, faces=faces, values=values, labels=[f"{v:.3g} mm" for v in values],
                  label_positions=label_positions, title=title, title_position=np.array([x0, plane_y_m, z_hi + step / 2]),
                  text_rotation=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
                  text_size_m=0.4 * step)
