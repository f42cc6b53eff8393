"""The planner's slices, colours, legend and summary (planning.slices): quads exactly where a field
is defined, values that are the prediction's own, the standard planes of a rig, clear refusals."""

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon import StereoRig
from uw_stereo_addon.errors import ValueRangeError
from uw_stereo_addon.planning.precision import Grid, observe, predict_volume
from uw_stereo_addon.planning.slices import (
    grid_slice,
    legend,
    legend_values,
    nearest_plane,
    plan_slices,
    ramp_colours,
    shown_field,
    summary,
)

SAMPLE_RIG = REPO / "sample_projects" / "flat_port_pair" / "rig.json"
GRID = Grid(x_m=(-0.5, 0.5), y_m=(-0.4, 0.4), z_m=(1.0, 2.0), shape=(5, 4, 6))


def test_quads_cover_exactly_the_finite_plane_with_the_fields_values(rng):
    values = rng.uniform(0.1, 5.0, GRID.shape)
    values[2, 1, 3] = np.nan  # a hole: the quads around it go
    values[:, :, 0] = np.nan  # an undefined border
    for axis in range(3):
        for index in range(GRID.shape[axis]):
            s = grid_slice(GRID, values, axis, index, "test")
            plane = np.take(values, index, axis=axis)
            finite = np.isfinite(plane)
            expected = sum(bool(finite[i:i + 2, j:j + 2].all()) for i in range(plane.shape[0] - 1)
                           for j in range(plane.shape[1] - 1))  # brute force over every cell
            assert len(s.faces) == expected
            assert s.position_m == GRID.axes()[axis][index] and np.all(s.grid_indices[:, axis] == index)
            ix, iy, iz = s.grid_indices.T
            np.testing.assert_array_equal(s.vertex_values, values[ix, iy, iz])
            np.testing.assert_array_equal(s.vertices, np.stack([GRID.axes()[k][s.grid_indices[:, k]]
                                                                for k in range(3)], -1))
            np.testing.assert_allclose(s.face_values, values[ix[s.faces], iy[s.faces], iz[s.faces]].mean(axis=1))
            if len(s.faces):
                assert set(np.unique(s.faces)) == set(range(len(s.vertices)))  # no stray vertex
                # every quad is one grid cell, all wound the same way round the plane's normal
                v = s.vertices[s.faces]
                normals = np.cross(v[:, 1] - v[:, 0], v[:, 3] - v[:, 0])
                assert np.all(np.abs(normals[:, [k for k in range(3) if k != axis]]) < 1e-12)
                assert len(np.unique(np.sign(normals[:, axis]))) == 1
                cell = np.delete(GRID.spacing_m, axis).prod()
                np.testing.assert_allclose(np.abs(normals[:, axis]), cell)
    assert len(grid_slice(GRID, values, 2, 0).faces) == 0  # all NaN: an empty slice, no error


def test_bad_slices_are_refused():
    values = np.ones(GRID.shape)
    with pytest.raises(ValueRangeError, match="shape"):
        grid_slice(GRID, values[:-1], 0, 0)
    with pytest.raises(ValueRangeError, match="index"):
        grid_slice(GRID, values, 1, 4)
    with pytest.raises(ValueRangeError, match=r"grid z: the range 1 to 2 m does not hold the slice at z = 2.500 m"):
        nearest_plane(GRID, 2, 2.5)


def test_nearest_plane():
    assert nearest_plane(GRID, 0, -0.5) == 0 and nearest_plane(GRID, 0, 0.5) == 4
    assert nearest_plane(GRID, 1, 0.0) in (1, 2)  # y at -0.4, -0.133, 0.133, 0.4
    assert nearest_plane(GRID, 2, 1.39) == 2  # z at 1.0, 1.2, 1.4, ...


def test_standard_slices_of_the_sample_rig_lie_in_the_overlap():
    rig = StereoRig.load_json(SAMPLE_RIG)
    grid = Grid(x_m=(-1.5, 1.5), y_m=(-1.0, 1.0), z_m=(0.3, 4.0), shape=(16, 15, 16))
    prediction = predict_volume(rig, grid)
    field, title, share = shown_field(prediction, "length_worst")
    assert field == "length_worst_pixels_mm" and share == "pixels only" and title.startswith("500 mm length")
    values = prediction.fields[shown_field(prediction, "depth")[0]]
    horizontal, vertical, at_2m = plan_slices(rig, grid, values, ranges_m=(2.0,))
    centre = rig.left_from_right(np.zeros(3)) / 2  # (0.125, 0, ~0.003)
    assert horizontal.axis == 1 and horizontal.position_m == pytest.approx(0.0)  # 15 points: y = 0 is on the grid
    assert vertical.axis == 0 and vertical.index == np.argmin(np.abs(grid.axes()[0] - centre[0]))
    assert at_2m.label == "range 2 m" and at_2m.index == np.argmin(np.abs(grid.axes()[2] - 2.0))
    for s in (horizontal, vertical, at_2m):
        assert len(s.faces) > 20
        assert observe(rig, s.vertices)[1].all()  # both cameras see every vertex, through water
    with pytest.raises(ValueRangeError, match="grid z"):
        plan_slices(rig, grid, values, ranges_m=(5.0,))


def test_total_where_the_rig_carries_a_calibration_covariance():
    rig = StereoRig.load_json(SAMPLE_RIG)
    cov = {"names": ["n_water", "rig.tx_m"], "matrix": [[1e-6, 0.0], [0.0, 1e-8]]}
    with_cov = StereoRig.from_dict({**rig.to_dict(), "metadata": {**rig.metadata, "parameter_covariance": cov}})
    grid = Grid(x_m=(-0.5, 0.5), y_m=(-0.5, 0.5), z_m=(1.0, 2.0), shape=(5, 5, 5))
    prediction = predict_volume(with_cov, grid)
    assert shown_field(prediction, "depth") == ("depth_total_mm", "depth sigma", "pixels + calibration")
    assert shown_field(prediction, "length_mean")[0] == "length_mean_total_mm"
    line = summary(prediction, "depth_total_mm", "depth sigma", "pixels + calibration")
    values = prediction.fields["depth_total_mm"]
    assert line == (f"overlap z 1.00-2.00 m; depth sigma: {np.nanmin(values):.3g}-{np.nanmax(values):.3g} mm "
                    f"(pixels + calibration)")
    with pytest.raises(ValueRangeError, match="quantity"):
        shown_field(prediction, "width")


def test_a_grid_the_cameras_do_not_share_is_refused():
    rig = StereoRig.load_json(SAMPLE_RIG)
    beside = predict_volume(rig, Grid(x_m=(20.0, 21.0), y_m=(-0.5, 0.5), z_m=(0.5, 1.0), shape=(3, 3, 3)))
    with pytest.raises(ValueRangeError, match="seen by both cameras"):
        shown_field(beside, "depth")


def test_ramp_and_legend():
    lo, hi = 0.4, 12.0
    ticks = legend_values(lo, hi, 6)
    assert ticks[0] == lo and ticks[-1] == hi and np.allclose(np.diff(np.log(ticks)), np.log(hi / lo) / 5)
    rgba = ramp_colours(np.array([0.1, lo, hi, 50.0]), lo, hi)
    assert rgba.shape == (4, 4) and np.all(rgba[:, 3] == 1.0)
    np.testing.assert_allclose(rgba[0], rgba[1])  # clipped at both ends
    np.testing.assert_allclose(rgba[2], rgba[3])
    linear = [(0.267 + 0.055) / 1.055, 0.005 * 1.055 ** 2.4 / 12.92, (0.329 + 0.055) / 1.055]  # viridis(0), sRGB
    np.testing.assert_allclose(rgba[1, :3], np.array(linear) ** [2.4, 1.0, 2.4] / [1.0, 1.055 ** 2.4, 1.0])
    luminance = ramp_colours(ticks, lo, hi)[:, :3] @ [0.2126, 0.7152, 0.0722]
    assert np.all(np.diff(luminance) > 0)  # brighter for a larger sigma
    assert np.all(ramp_colours(np.array([2.0]), 2.0, 2.0)[0, :3] > 0)  # one value: the ramp's middle
    with pytest.raises(ValueRangeError, match="colour ramp"):
        ramp_colours(ticks, 0.0, hi)


def test_legend_lies_beside_the_grid_in_the_slice_plane():
    bar = legend(GRID, 0.4, 12.0, "depth sigma, mm (pixels only)", plane_y_m=0.1, count=5)
    assert bar.labels == ["0.4 mm", "0.936 mm", "2.19 mm", "5.13 mm", "12 mm"]  # 0.4 * 30^(k/4)
    np.testing.assert_allclose(bar.values, legend_values(0.4, 12.0, 5))
    assert bar.vertices.shape == (20, 3) and bar.faces.shape == (5, 4) and np.all(bar.vertices[:, 1] == 0.1)
    assert bar.vertices[:, 0].min() > GRID.x_m[1]  # beside the volume, not over it
    np.testing.assert_allclose([bar.vertices[:, 2].min(), bar.vertices[:, 2].max()], GRID.z_m)
    swatch_z = bar.vertices[bar.faces][:, :, 2].mean(axis=1)
    np.testing.assert_allclose(bar.label_positions[:, 2], swatch_z)  # each label beside its swatch
    assert np.all(np.diff(swatch_z) > 0)  # the smallest value nearest the cameras
    R = bar.text_rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3))
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ [0, 0, 1], [0, -1, 0])  # a text faces up in the rig (-y)
    assert bar.title_position[2] > GRID.z_m[1]
