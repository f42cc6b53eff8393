"""Refractive bundle adjustment on synthetic observations: exact projections of boards by known
housings, 0.05 px noise (about what detection achieves on the 1600x1200 renders, see
benchmarks/render_oracle.py) and one 12 px outlier. Tolerances are the issue's (port distance within
2 mm close / 1 mm far, tilt within 0.15 / 0.1 deg) and every error within 2.5 reported sigmas."""

from types import SimpleNamespace

import numpy as np
import pytest

from uw_stereo_addon.calibration.refractive import HousingFacts, calibrate_refractive
from uw_stereo_addon.errors import CalibrationError
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.imaging.synthetic import sample_poses
from uw_stereo_addon.imaging.targets import parse_target

BOARD = parse_target("chessboard:9x6:40")


def views_of(rig, n, rng, depth=(0.8, 2.5), noise_px=0.05):
    out = []
    for k, pose in enumerate(sample_poses(rig, BOARD.outline, n, depth_range_m=depth, seed=7)):
        X = pose.apply(BOARD.points)
        left = rig.left.project(X).pixels + rng.normal(0, noise_px, (len(X), 2))
        right = rig.right.project(rig.right_from_left(X)).pixels + rng.normal(0, noise_px, (len(X), 2))
        out.append(SimpleNamespace(name=f"{k:04d}", ids=np.arange(len(X)), object_points=BOARD.points,
                                   left=left, right=right))
    return out


def facts_of(rig, **over):
    return tuple(HousingFacts(glass_thickness_m=c.port.glass_thickness_m, n_glass=c.port.n_glass,
                              n_water=c.port.n_water, **over) for c in (rig.left, rig.right))


@pytest.mark.parametrize("housing, d_tol_mm, tilt_tol_deg", [("thin_close", 2.0, 0.15), ("thick_far", 1.0, 0.1),
                                                             ("tilted", 1.0, 0.1)])
def test_recovers_the_housings(housing, d_tol_mm, tilt_tol_deg, rng):
    rig = example_rig(housing)
    views = views_of(rig, 15, rng)
    views[4].left[10] += [12.0, -8.0]  # a wrong detected corner
    result = calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, views, facts_of(rig))
    assert result.rms_px < 0.1
    assert any("outlier" in w for w in result.warnings)
    for side, cam in (("left", rig.left), ("right", rig.right)):
        d, sd = result.parameters[f"{side}.interface_distance_m"]
        tilt, st = result.parameters[f"{side}.tilt_deg"]
        assert abs(d - cam.port.interface_distance_m) * 1e3 < d_tol_mm
        assert abs(d - cam.port.interface_distance_m) < 2.5 * sd
        assert abs(tilt - cam.port.tilt_deg) < tilt_tol_deg
        angle = np.degrees(np.arccos(np.clip(result.rig.left.port.normal @ rig.left.port.normal, -1, 1)))
        assert angle < tilt_tol_deg
    assert result.correlations[("left.interface_distance_m", "right.interface_distance_m")] > 0.5  # DESIGN.md: the two d move together


def test_water_index_can_be_estimated(rng):
    rig = example_rig("thick_far")
    views = views_of(rig, 15, rng, depth=(0.6, 2.5))
    facts = facts_of(rig, initial_distance_m=0.05)
    facts = tuple(HousingFacts(glass_thickness_m=f.glass_thickness_m, n_glass=f.n_glass, n_water=1.333,
                               initial_distance_m=0.05) for f in facts)
    result = calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, views, facts,
                                  estimate_water=True)
    n, sigma = result.parameters["n_water"]
    assert abs(n - rig.left.port.n_water) < max(3 * sigma, 5e-4)


def test_boards_at_one_distance_are_flagged(rng):
    rig = example_rig("thick_far")
    views = views_of(rig, 8, rng, depth=(1.5, 1.6))
    result = calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, views, facts_of(rig))
    assert any("hardly be told apart" in w for w in result.warnings)


def test_single_image_of_a_3d_target(rng):
    """Seed 000's single-image mode: one stereo view of the two-plane target gives the housings."""
    target = parse_target("twoplane:9x6:40")
    rig = example_rig("thin_close")
    pose = sample_poses(rig, target.outline, 1, depth_range_m=(1.1, 1.4), max_tilt_deg=15, seed=2)[0]
    X = pose.apply(target.points)
    view = SimpleNamespace(name="one", ids=np.arange(len(X)), object_points=target.points,
                           left=rig.left.project(X).pixels + rng.normal(0, 0.05, (len(X), 2)),
                           right=rig.right.project(rig.right_from_left(X)).pixels + rng.normal(0, 0.05, (len(X), 2)))
    result = calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, [view], facts_of(rig))
    for side, cam in (("left", rig.left), ("right", rig.right)):
        d, sd = result.parameters[f"{side}.interface_distance_m"]
        assert abs(d - cam.port.interface_distance_m) < max(2.5 * sd, 1e-3) and sd < 3e-3


def test_too_few_views_and_nans(rng):
    rig = example_rig("thick_far")
    views = views_of(rig, 3, rng)
    with pytest.raises(CalibrationError, match="needs at least 3"):
        calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, views[:2], facts_of(rig))
    views[1].right[3] = np.nan
    with pytest.raises(CalibrationError, match="NaN"):
        calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, views, facts_of(rig))


def test_refractive_beats_the_pinhole_baseline_away_from_the_boards(rng):
    """Seed 001/002's workaround fits the boards' distances well and extrapolates badly: lengths of a
    500 mm bar at 0.8-3.5 m from boards at 1-2.5 m (the bar's ends imaged without noise, so what is
    compared is the calibrations' error alone)."""
    from uw_stereo_addon.calibration.baselines import pinhole_underwater
    from uw_stereo_addon.reconstruction.triangulation import triangulate_midpoint

    rig = example_rig("thick_far")
    views = views_of(rig, 15, rng, depth=(1.0, 2.5))
    refractive = calibrate_refractive(rig.left.pinhole, rig.right.pinhole, rig.R, rig.T, views, facts_of(rig))
    baseline = pinhole_underwater(views, rig.left.image_size, rig.left.pinhole, rig.right.pinhole)
    assert 1.25 < baseline.focal_ratio[0] < 1.45  # ~ n_water ([2] Table II)
    errors = {"refractive": [], "pinhole": []}
    for depth in np.linspace(0.8, 3.5, 12):
        ends = np.array([[-0.25, 0.05, depth], [0.25, -0.05, depth + 0.05]])
        length = np.linalg.norm(ends[1] - ends[0])
        left = rig.left.project(ends).pixels
        right = rig.right.project(rig.right_from_left(ends)).pixels
        for name, model in (("refractive", refractive.rig), ("pinhole", baseline.rig)):
            X, _ = triangulate_midpoint(model, left, right)
            errors[name].append((np.linalg.norm(X[1] - X[0]) - length) / length)
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()}
    assert np.max(np.abs(errors["refractive"])) < 0.0015  # 0.15 %
    assert rms["pinhole"] > 5 * rms["refractive"]


def test_joint_adjustment_absorbs_in_air_intrinsics_errors(rng):
    """In-air intrinsics off by a few sigma spoil the two-step port distance; adjusting them jointly
    with the in-air views recovers it, and its sigma covers the error."""
    from uw_stereo_addon import PinholeCamera

    rig = example_rig("thick_far")
    air_rig = example_rig("air")
    water = views_of(rig, 12, rng, depth=(0.8, 2.5))
    air = views_of(air_rig, 12, rng, depth=(0.5, 1.2))
    K = rig.left.pinhole.K.copy()
    K[0, 0] += 2.0  # fx 2 px too long
    K[0, 2] -= 1.5  # cx 1.5 px to the left
    wrong_left = PinholeCamera(K=K, image_size=rig.left.image_size, dist=rig.left.pinhole.dist)
    facts = facts_of(rig)
    two_step = calibrate_refractive(wrong_left, rig.right.pinhole, rig.R, rig.T, water, facts)
    joint = calibrate_refractive(wrong_left, rig.right.pinhole, rig.R, rig.T, water, facts, air_views=air)
    d_true = rig.left.port.interface_distance_m
    d2, s2 = two_step.parameters["left.interface_distance_m"]
    dj, sj = joint.parameters["left.interface_distance_m"]
    assert abs(d2 - d_true) > 3 * s2  # the two-step result is confidently wrong
    assert abs(dj - d_true) < 2.5 * sj and sj < 2e-3
    fx, sfx = joint.parameters["left.fx"]
    assert abs(fx - rig.left.pinhole.fx) < 3 * sfx
    assert "in air: 0000" in joint.per_view_rms_px
