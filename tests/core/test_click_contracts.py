"""Contracts of the click tools (measurement/clicks.py) that the accuracy tests do not pin, found by
mutation testing (scripts/mutation_score.py): distances to a polyline, which click a refusal
names, where a saddle is refused."""

import numpy as np
import pytest

from uw_stereo_addon import MeasurementError
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.measurement.clicks import check_clicks, curve_distance_px, nearest_saddle, refine_saddle


def test_distance_to_a_polyline():
    curve = np.array([[0.0, 0.0], [10.0, 0.0], [np.nan, np.nan], [10.0, 10.0]])
    assert curve_distance_px(curve, (5, 3)) == pytest.approx(3.0)
    assert curve_distance_px(curve, [13.0, 5.0]) == pytest.approx(3.0)  # beside the second segment
    assert curve_distance_px(curve, (-4.0, 3.0)) == pytest.approx(5.0)  # beyond the first vertex
    assert curve_distance_px(curve, (14.0, 13.0)) == pytest.approx(5.0)  # beyond the last vertex
    assert curve_distance_px(np.array([[1.0, 2.0]]), (4.0, 6.0)) == pytest.approx(5.0)  # one vertex
    assert curve_distance_px(np.array([[1.0, 2.0], [np.nan, 0.0]]), (4.0, 6.0)) == pytest.approx(5.0)
    assert curve_distance_px(np.full((3, 2), np.nan), (0.0, 0.0)) == float("inf")
    assert curve_distance_px(np.zeros((0, 2)), (0.0, 0.0)) == float("inf")
    # a segment of zero length is its point
    assert curve_distance_px(np.array([[2.0, 2.0], [2.0, 2.0]]), (2.0, 5.0)) == pytest.approx(3.0)


@pytest.fixture(scope="module")
def rig():
    return example_rig("thick_far").scaled(0.5)


def test_a_click_outside_its_image_is_named(rig):
    w, h = rig.left.image_size
    good = [[400.0, 300.0], [410.0, 305.0], [420.0, 310.0]]
    for side, index in (("left", 1), ("right", 2)):
        clicks = {"left": [list(p) for p in good], "right": [[p[0] - 60.0, p[1]] for p in good]}
        clicks[side][index] = [w + 0.2, 10.0]
        with pytest.raises(MeasurementError, match=rf"^{side} click {index + 1} at \({w + 0.2:.1f}, 10\.0\) px "
                                                   rf"is outside the {w}x{h} image$"):
            check_clicks(rig, clicks["left"], clicks["right"])
    # the edges of the sensor are inside
    assert check_clicks(rig, [[-0.5, -0.5]], [[w - 0.5, h - 0.5]], max_curve_px=np.inf) == []


def test_a_right_click_off_the_curve_is_warned_with_its_number_and_distance(rig):
    X = np.array([[0.1, 0.05, 1.5], [-0.2, 0.1, 2.0]])
    left = rig.left.project(X).pixels
    right = rig.right.project(rig.right_from_left(X)).pixels
    assert check_clicks(rig, left, right) == []
    off = right + [[0.0, 0.0], [0.0, 5.0]]
    warnings = check_clicks(rig, left, off)
    assert len(warnings) == 1 and warnings[0].startswith("point 2: the right click is 5.0 px from the epipolar curve")
    assert "(more than 3 px)" in warnings[0]
    assert check_clicks(rig, left, off, max_curve_px=5.5) == []
    assert check_clicks(rig, left, right + [[0.0, 3.5], [0.0, 0.0]], max_curve_px=3.0)[0].startswith("point 1:")
    assert check_clicks(rig, left, off, max_curve_px=np.inf) == []  # only the in-image check


def _checker(size=64, corner=(31.5, 30.5)):  # a hard-edged checker: its corner between pixels
    y, x = np.mgrid[0:size, 0:size].astype(float)
    return np.where((x - corner[0]) * (y - corner[1]) > 0, 200.0, 40.0).astype(np.float32)


def test_saddle_refinement_refuses_points_off_the_image_by_name():
    image = _checker()
    for px in ((-0.1, 30.0), (63.1, 30.0), (30.0, -0.1), (30.0, 63.1), (np.nan, 30.0)):
        for refine in (refine_saddle, nearest_saddle):
            with pytest.raises(MeasurementError, match=r"px is not inside the 64x64 image"):
                refine(image, px)
    # the image's own corner pixels are inside (then no saddle there)
    for px in ((0.0, 0.0), (63.0, 63.0), (0.0, 63.0), (63.0, 0.0)):
        with pytest.raises(MeasurementError, match="checker corner"):  # none there, or it does not settle
            refine_saddle(image, px)
    assert np.allclose(refine_saddle(image, (30.0, 31.0)), (31.5, 30.5), atol=0.01)
    assert np.allclose(nearest_saddle(image, (36.0, 26.0)), (31.5, 30.5), atol=0.01)


def test_distance_to_a_finely_sampled_curve():
    t = np.arange(0.0, 2.0, 0.05)  # vertices 0.05 px apart: segments far shorter than a pixel
    curve = np.column_stack([t, np.zeros_like(t)])
    assert curve_distance_px(curve, (1.0125, 0.3)) == pytest.approx(0.3, abs=1e-12)


def test_the_epipolar_check_uses_the_depths_given(rig):
    X = np.array([[0.3, 0.1, 6.0]])  # 6 m away
    left, right = rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels
    assert check_clicks(rig, left, right) == []  # the default depths reach 10 m
    warnings = check_clicks(rig, left, right, depth_range_m=(0.3, 1.0))
    assert len(warnings) == 1 and warnings[0].startswith("point 1:")
