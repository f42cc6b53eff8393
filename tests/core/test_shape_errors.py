"""Every public function of the geometry and measurement core that takes arrays names the argument
of the wrong shape (found by mutation testing: these names could change unseen)."""

import numpy as np
import pytest

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.fermat import fermat_project
from uw_stereo_addon.io.arrays import ShapeError
from uw_stereo_addon.measurement import measures
from uw_stereo_addon.measurement.clicks import check_clicks, epipolar_curve

RIG = example_rig("thick_far").scaled(0.25)
DOME = example_rig("dome").scaled(0.25)
PX2, PX3 = np.zeros((4, 2)), np.zeros((4, 3))
PLANE = measures.fit_plane([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])

CALLS = [
    ("pixels", lambda bad: RIG.left.pinhole.in_image(bad), 3),
    ("xy", lambda bad: RIG.left.pinhole.normalized_to_pixels(bad), 3),
    ("pixels", lambda bad: RIG.left.pinhole.pixels_to_normalized(bad), 3),
    ("xy", lambda bad: RIG.left.pinhole.distort(bad), 3),
    ("xy_distorted", lambda bad: RIG.left.pinhole.undistort_normalized(bad), 3),
    ("directions", lambda bad: RIG.left.pinhole.in_view(bad), 2),
    ("points_cam", lambda bad: RIG.left.pinhole.project(bad), 2),
    ("points_cam", lambda bad: RIG.left.port.in_water(bad), 2),
    ("points_cam", lambda bad: RIG.left.port.air_directions(bad), 2),
    ("points_cam", lambda bad: DOME.left.port.in_water(bad), 2),
    ("points_cam", lambda bad: DOME.left.port.air_directions(bad), 2),
    ("points_cam", lambda bad: RIG.left.in_water(bad), 2),
    ("points_cam", lambda bad: RIG.left.air_directions(bad), 2),
    ("points_cam", lambda bad: fermat_project(RIG.left, bad), 2),
    ("left_px", lambda bad: epipolar_curve(RIG, bad), 3),
    ("left_px", lambda bad: check_clicks(RIG, bad, PX2), 3),
    ("right_px", lambda bad: check_clicks(RIG, PX2, bad), 3),
    ("left_px", lambda bad: measures.measure_polyline(RIG, bad, PX2), 3),
    ("right_px", lambda bad: measures.measure_polyline(RIG, PX2, bad), 3),
    ("left_px", lambda bad: measures.measure_segments(RIG, bad, PX2), 3),
    ("right_px", lambda bad: measures.measure_segments(RIG, PX2, bad), 3),
    ("left_px", lambda bad: measures.measure_height(RIG, bad, PX2), 3),
    ("right_px", lambda bad: measures.measure_height(RIG, PX2, bad), 3),
    ("points", lambda bad: measures.fit_plane(bad), 2),
    ("points", lambda bad: measures.heights_above(PLANE, bad), 2),
    ("normal", lambda bad: measures.heights_above_plane(bad, 1.0, PX3), 2),
    ("points", lambda bad: measures.heights_above_plane([0.0, 0.0, 1.0], 1.0, bad), 2),
]


@pytest.mark.parametrize("name, call, width", CALLS, ids=[f"{i}-{c[0]}" for i, c in enumerate(CALLS)])
def test_a_wrong_shape_is_named(name, call, width):
    with pytest.raises(ShapeError, match=rf"^{name}: expected an array of shape \(\.\.\., {5 - width}\), got shape"):
        call(np.zeros((4, width)))
