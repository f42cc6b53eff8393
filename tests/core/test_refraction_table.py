"""The refraction table (geometry/refraction_table.py) and the measurements of many rows
(measurement/measures.py) as functions, against physics the product does not compute: a flat port
at the lens magnifies by n_water / n_air, a pinhole fitted at one distance is right only there, a
height above a known plane is the distance to it. Found untested by mutation testing
(scripts/mutation_score.py): before, only the command line and the Blender report ran them."""

import numpy as np
import pytest

from uw_stereo_addon import MeasurementError, UWStereoError
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.refraction_table import (fit_absorbing_pinhole, format_table, refraction_table,
                                                       rig_table_lines, round_trip_px)
from uw_stereo_addon.measurement.measures import heights_above_plane, measure_polyline, measure_segments


@pytest.fixture(scope="module")
def thin():
    return example_rig("thin_close").scaled(0.25).left


def test_a_pinhole_fitted_underwater_magnifies_by_the_water_index(thin):
    pinhole = fit_absorbing_pinhole(thin, 2.0, grid_step_px=20.0)
    ratio = thin.port.n_water / thin.port.n_air
    # a thin port at the lens: the paraxial image is the in-air one magnified by n_water / n_air
    assert pinhole.fx / thin.pinhole.fx == pytest.approx(ratio, rel=0.01)
    assert pinhole.fy / thin.pinhole.fy == pytest.approx(ratio, rel=0.01)
    assert pinhole.cx == pytest.approx(thin.pinhole.cx, abs=0.5) and pinhole.cy == pytest.approx(thin.pinhole.cy, abs=0.5)
    assert pinhole.image_size == thin.image_size


def test_the_table_shows_the_in_air_error_and_the_absorbed_one_only_away_from_the_reference(thin):
    rows = refraction_table(thin, [0.5, 1.5, 6.0], reference_m=1.5, grid_step_px=20.0)
    assert [r.distance_m for r in rows] == [0.5, 1.5, 6.0]
    w = thin.image_size[0]
    for r in rows:
        # the in-air pinhole is off by about (n - 1) times the distance from the centre: tens of px
        assert 0.05 * w < r.shift_mean_px < r.shift_max_px < 0.5 * w
        assert 0.0 < r.absorbed_mean_px < 0.9 * r.absorbed_max_px  # per pixel: the mean well under the max
    near, ref, far = rows
    assert ref.absorbed_max_px < 0.05
    assert near.absorbed_mean_px > 5 * ref.absorbed_mean_px and far.absorbed_mean_px > 5 * ref.absorbed_mean_px
    text = format_table(rows, reference_m=1.5)
    lines = text.splitlines()
    assert lines[0] == ("| distance (m) | refraction vs in-air pinhole: mean / max (px) | pinhole fitted underwater "
                        "at 1.5 m: mean / max (px) |")
    assert lines[1] == "|---:|---:|---:|" and len(lines) == 5
    assert lines[3] == (f"| 1.50 | {ref.shift_mean_px:.1f} / {ref.shift_max_px:.1f} | {ref.absorbed_mean_px:.3f} / "
                        f"{ref.absorbed_max_px:.3f} |")


def test_the_table_refuses_what_it_cannot_tabulate(thin):
    bare = example_rig("air").left
    with pytest.raises(UWStereoError, match="^this camera has no housing: there is no refraction to tabulate$"):
        refraction_table(bare, [1.0])
    inside = thin.water_depth_m / 2
    with pytest.raises(UWStereoError, match=rf"^reference distance {inside:g} m is not beyond the port's outer glass"):
        refraction_table(thin, [1.0], reference_m=inside)
    far = example_rig("thick_far").scaled(0.25).left
    on_glass = far.water_depth_m  # exactly on the outer surface: not in the water
    with pytest.raises(UWStereoError, match=rf"^distance {on_glass:g} m is not beyond the port's outer glass surface "
                                            rf"\({far.water_depth_m * 1e3:.1f} mm from the lens\): give distances"):
        refraction_table(far, [1.0, on_glass])


def test_the_defaults_are_the_documented_ones(thin):
    assert refraction_table(thin, [1.0, 3.0]) == refraction_table(thin, [1.0, 3.0], reference_m=1.5, grid_step_px=40.0)
    assert fit_absorbing_pinhole(thin, 2.0).equals(fit_absorbing_pinhole(thin, 2.0, grid_step_px=40.0))
    rig = example_rig("thin_close").scaled(0.25)
    lines = list(rig_table_lines(rig, [1.0]))
    assert lines == list(rig_table_lines(rig, [1.0], reference_m=1.5, grid_step_px=40.0))
    assert lines[1].endswith("(grid every 40 px)") and "at 1.5 m" in lines[2]


def test_points_at_depth_lie_on_their_rays_at_that_depth(thin):
    from uw_stereo_addon.geometry.refraction_table import points_at_depth

    px = thin.pinhole.pixel_grid(50.0).reshape(-1, 2)
    for depth in (0.5, 2.0):
        X = points_at_depth(thin, px, depth)
        assert np.allclose(X @ thin.axis, depth, atol=1e-12)
        assert np.abs(thin.project(X).pixels - px).max() < 1e-6


def test_round_trip_over_the_image(thin):
    assert round_trip_px(thin, grid_step_px=40.0) < 1e-6
    assert round_trip_px(thin, depths_m=(thin.water_depth_m / 2,)) == 0.0  # depths inside the port: skipped
    assert round_trip_px(thin, depths_m=(thin.water_depth_m,)) == 0.0  # on the glass: skipped too
    # a skipped depth does not end the list
    assert round_trip_px(thin, (thin.water_depth_m / 2, 3.0)) == round_trip_px(thin, (3.0,)) > 0.0


def test_the_rig_table_comes_camera_by_camera():
    rig = example_rig("thin_close").scaled(0.25)
    lines = rig_table_lines(rig, [1.0, 3.0], reference_m=2.0, grid_step_px=40.0)
    assert next(lines) == ""
    assert next(lines) == "left camera: image displacement by the port, over the whole image (grid every 40 px)"
    table = next(lines)
    assert table == format_table(refraction_table(rig.left, [1.0, 3.0], reference_m=2.0, grid_step_px=40.0),
                                 reference_m=2.0)
    rest = list(lines)
    assert rest[0] == "" and rest[1].startswith("right camera: image displacement") and len(rest) == 3
    bare = example_rig("air")
    assert list(rig_table_lines(bare, [1.0])) == ["", "left camera: no housing, no refraction.",
                                                  "", "right camera: no housing, no refraction."]


@pytest.fixture(scope="module")
def rig():
    return example_rig("thick_far").scaled(0.5)


def _pixels(rig, X):
    return rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels


def test_segments_are_measured_row_by_row_and_a_bad_row_is_named(rig):
    ends = np.array([[[0.0, 0.0, 1.5], [0.3, 0.0, 1.5]], [[-0.2, 0.1, 2.0], [-0.2, -0.3, 2.2]]])
    left, right = _pixels(rig, ends.reshape(-1, 3))
    rows = measure_segments(rig, left.reshape(2, 2, 2), right.reshape(2, 2, 2), pixel_sigma=0.2)
    assert [m.length_m for m in rows] == pytest.approx([0.3, np.hypot(0.4, 0.2)], abs=1e-9)
    single = measure_polyline(rig, left[2:], right[2:], pixel_sigma=0.2)
    assert rows[1].sigma_m == pytest.approx(single.sigma_m, rel=1e-12)
    assert measure_segments(rig, left, right)[0].sigma_m > rows[0].sigma_m  # pixel_sigma 0.3 by default
    bad = right.copy()
    bad[3] = [1e6, 1e6]
    with pytest.raises(MeasurementError, match=r"^row 2: "):
        measure_segments(rig, left, bad)


def test_heights_above_a_plane_kept_as_four_numbers():
    n = np.array([0.0, -0.6, -0.8])
    d = -1.0  # n . X = d: the plane through (0, 0, 1.25) facing the camera
    points = np.array([[0.0, 0.0, 1.25], [0.1, 0.0, 1.25 - 0.05 / 0.8], [0.0, 0.3, 1.25 - 0.6 * 0.3 / 0.8 + 0.02]])
    h = heights_above_plane(n, d, points)
    assert h.heights_m == pytest.approx([0.0, 0.05, -0.016], abs=1e-12)
    assert h.top == 1 and h.foot == pytest.approx(points[1] - 0.05 * n, abs=1e-12)
    assert n @ h.foot == pytest.approx(d, abs=1e-12)
    assert heights_above_plane(n, d, points[2]).top == 0  # one point
    with pytest.raises(MeasurementError, match="^heights above a plane need 1 or more points, got none$"):
        heights_above_plane(n, d, np.zeros((0, 3)))
    with pytest.raises(Exception, match="normal"):
        heights_above_plane([0.0, 1.0], d, points)
