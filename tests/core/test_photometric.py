"""Photometric fits of the base plane and of specimen tops, on the sample project's Cycles renders of
the specimen plate (800x600, true rig of the renders)."""

import json
from pathlib import Path

import numpy as np
import pytest

from uw_stereo_addon.geometry.poses import Pose
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import load_grey
from uw_stereo_addon.imaging.sampling import sample_bilinear
from uw_stereo_addon.imaging.specimens import Specimens
from uw_stereo_addon.measurement.measures import MeasurementError, Plane, fit_plane, heights_above, measure_height
from uw_stereo_addon.measurement.photometric import (
    _seen_by_both,
    fit_plane_photometric,
    fit_top,
    refine_height,
)

SPECIMENS = Path(__file__).resolve().parents[2] / "sample_projects" / "flat_port_pair" / "specimens"


@pytest.fixture(scope="module")
def scene():
    """(true rig, left image, right image, pose, true plane) of the sample's first specimen pair."""
    gt = json.loads((SPECIMENS / "ground_truth.json").read_text())
    image = gt["images"][0]
    pose = Pose(R=np.array(image["left_from_target"]["R"]), t=np.array(image["left_from_target"]["t_m"]))
    normal = -pose.R[:, 2]  # the plate's normal towards the cameras (the specimens rise along it)
    plane = Plane(normal=normal, d=float(normal @ pose.t), rms_m=0.0, mean_abs_m=0.0, max_abs_m=0.0, count=3)
    return (StereoRig.from_dict(gt["rig"]), load_grey(SPECIMENS / "left" / image["name"]),
            load_grey(SPECIMENS / "right" / image["name"]), pose, plane)


def test_bilinear_sampling_is_exact_between_pixels_and_nan_outside():
    image = np.arange(20.0).reshape(4, 5)
    px = np.array([[1.0, 2.0], [1.5, 2.0], [1.25, 2.5], [-0.1, 1.0], [np.nan, 1.0]])
    v = sample_bilinear(image, px)
    assert v[0] == image[2, 1] and v[1] == 11.5 and v[2] == pytest.approx(0.5 * (11.25 + 16.25))
    assert np.isnan(v[3]) and np.isnan(v[4])


def test_a_surface_turned_away_from_a_camera_is_not_sampled(scene):
    rig = scene[0]
    X = np.array([[0.0, 0.0, 1.0]] * 3)
    normals = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [1.0, 0.0, -0.1]])  # facing, away, grazing
    assert _seen_by_both(rig, X, normals).tolist() == [True, False, False]


@pytest.mark.parametrize("k, profile", [(0, "cone"), (3, "dome")])
def test_a_top_is_found_from_a_start_millimetres_off(scene, k, profile):
    """A cone's apex and a dome's top from a start 1.5 mm off (about 1 px), with the true plane:
    the height within 0.3 mm, the right profile chosen, the images agreeing on the fitted surface."""
    rig, left, right, pose, plane = scene
    target = Specimens()
    apex = pose.apply(target.points[k])
    start = apex + 1.5e-3 * plane.normal + np.array([0.8, -0.6, 0.0]) * 1e-3
    radius = 0.5 * (list(target.cones + target.domes)[k][3] + 0.02)
    fit = fit_top(rig, left, right, start, plane, radius)
    height = float(heights_above(plane, fit.points[0]))
    assert abs(height - target.heights_m[k]) < 3e-4 < abs(float(heights_above(plane, start)) - target.heights_m[k])
    assert fit.profile == profile and fit.correlation > 0.99
    assert np.allclose(fit.left_px, rig.left.project(fit.points).pixels)


def test_the_base_plane_is_fitted_around_the_base_points(scene):
    """From a plane 3 mm off and tilted 2 degrees, the fitted plane passes within 0.1 mm of the true
    one at every base point; the left clicks are kept and the right pixels move onto the fitted plane."""
    rig, left, right, pose, true_plane = scene
    ring = pose.apply(Specimens().base_ring(0))
    left_px = rig.left.project(ring).pixels + 0.3
    tilt = np.radians(2.0)
    n = true_plane.normal * np.cos(tilt) + np.cross(true_plane.normal, [1.0, 0.0, 0.0]) * np.sin(tilt)
    n /= np.linalg.norm(n)
    start = Plane(normal=n, d=float(n @ ring.mean(axis=0)) + 3e-3, rms_m=0, mean_abs_m=0, max_abs_m=0, count=3)
    plane, fit = fit_plane_photometric(rig, left, right, left_px, start)
    assert np.max(np.abs(heights_above(true_plane, fit.points))) < 1e-4
    assert np.max(np.abs(heights_above(plane, fit.points))) < 1e-9 and fit.correlation > 0.99
    assert np.array_equal(fit.left_px, left_px)
    assert np.allclose(fit.right_px, rig.right.project(rig.right_from_left(fit.points)).pixels)


def test_refined_height_clicks_measure_within_half_a_millimetre(scene):
    """0.3 px clicks of a dome's top and its base ring: 0.5-1 mm off as clicked here, within 0.5 mm
    of the true height once refined; nothing moves when nothing is asked."""
    rig, left, right, pose, _ = scene
    target = Specimens()
    X = pose.apply(np.vstack([target.points[2], target.base_ring(2)]))
    rng = np.random.default_rng(3)
    ql = rig.left.project(X).pixels + rng.normal(0, 0.3, (len(X), 2))
    qr = rig.right.project(rig.right_from_left(X)).pixels + rng.normal(0, 0.3, (len(X), 2))
    clicked = measure_height(rig, ql, qr).height_m
    left_px, right_px, warnings = refine_height(rig, left, right, ql, qr)
    refined = measure_height(rig, left_px, right_px).height_m
    assert abs(refined - target.heights_m[2]) < 5e-4 < abs(clicked - target.heights_m[2]) and not warnings
    assert np.array_equal(left_px[1:], ql[1:])
    same = refine_height(rig, left, right, ql, qr, plane_points=[False] * (len(X) - 1), top=False)
    assert np.array_equal(same[0], ql) and np.array_equal(same[1], qr)


def test_bad_requests_are_refused_with_their_reason(scene):
    rig, left, right, pose, plane = scene
    X = pose.apply(np.vstack([Specimens().points[2], Specimens().base_ring(2)]))
    ql, qr = rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels
    with pytest.raises(MeasurementError, match="3 or more base points, 2 are marked"):
        refine_height(rig, left, right, ql, qr, plane_points=[True, True] + [False] * (len(X) - 3))
    with pytest.raises(MeasurementError, match="one flag per base point"):
        refine_height(rig, left, right, ql, qr, plane_points=[True])
    with pytest.raises(MeasurementError, match="the top point and 3 or more base points"):
        refine_height(rig, left, right, ql[:3], qr[:3])
    with pytest.raises(MeasurementError, match="fit radius must be positive"):
        fit_top(rig, left, right, X[0], plane, 0.0)
    with pytest.raises(MeasurementError, match="too few pixels"):
        fit_top(rig, left, right, X[0], plane, 0.002)
    with pytest.raises(MeasurementError, match="top profiles: expected some of cone, dome"):
        fit_top(rig, left, right, X[0], plane, 0.02, profiles=("pyramid",))
    with pytest.raises(MeasurementError, match="a plane needs 3 or more base points"):
        fit_plane_photometric(rig, left, right, ql[1:3], fit_plane(X[1:]))
