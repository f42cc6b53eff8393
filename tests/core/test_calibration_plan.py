"""Calibration planning (planning.calibration_plan): the predicted sigmas against the scatter of repeated
calibrations, the physics the plan must show, recommend(), the command line and bad input.

The acceptance: the thick_far housing at 800x600 (example_rig scaled by 0.5), 15 underwater boards
(9x6, 40 mm) at 1-2.5 m tilted up to 40 deg, 0.2 px Gaussian noise per image coordinate, the two-step
calibration (the true in-air intrinsics kept fixed) with the water index estimated, 48 repeats (noise
seeds 11-58, two worker processes): sample standard deviation / predicted sigma, when this was written,
d left 0.89, d right 0.91, tilt left 0.97, tilt right 1.03, n_water 1.14 (asserted within 0.75-1.25).
Over 200 other repeats of the same plan (seeds 1000-1049, 2000-2049, 3000-3099, run once outside the
tests) they were 1.04, 1.04, 1.01, 1.04, 0.98. With n repeats a sample standard deviation scatters by
about 1 / sqrt(2 (n - 1)) (10 % for 48), so the 25 % tolerance needs this many: resampling those 200,
a draw of 24 repeats fails it ~24 % of the time, of 40 ~5 %, of 48 ~2 %. The same repeats against the
prediction with the pixel sigma halved (ratios 1.78-2.27) or with the stereo extrinsics wrongly freed
(d ratios 0.56-0.61) fall outside, so the test can fail. A wrong glass thickness would not show:
sigma(d) changes by < 2 % from 0 to 50 mm of glass here.
"""

import argparse
import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from unittest import mock

import numpy as np
import pytest

from uw_stereo_addon.calibration.observations import StereoView
from uw_stereo_addon.calibration.refractive import HousingFacts, calibrate_refractive
from uw_stereo_addon.cli.plan_calibration import add_plan_calibration
from uw_stereo_addon.errors import CalibrationError, UWStereoError, ValueRangeError
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.refractive import RefractiveCamera
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.targets import parse_target
from uw_stereo_addon.planning.board_recommendation import recommend
from uw_stereo_addon.planning.calibration_plan import PlannedViews, predict_calibration
from uw_stereo_addon.planning.pinhole import simulated_views
from uw_stereo_addon.reconstruction.uncertainty import calibration_covariance

BOARD = parse_target("chessboard:9x6:40")
RIG = example_rig("thick_far").scaled(0.5)  # 800x600, the same field of view
WATER = PlannedViews(15, (1.0, 2.5), 40.0, seed=2)
PIXEL_SIGMA = 0.2
REPEATS = 48
SEED = 11
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
COMPARED = ("left.interface_distance_mm", "right.interface_distance_mm", "left.tilt_deg", "right.tilt_deg", "n_water")
DESIGN = {"kind": "uw-stereo rig design", "schema_version": 1, "name": "test", "image_size_px": [800, 600],
          "pixel_pitch_um": 3.0, "focal_length_mm": 2.1, "baseline_mm": 250, "toe_in_deg": 3,
          "port": {"type": "flat", "interface_distance_mm": 40, "glass_thickness_mm": 10, "n_glass": 1.49,
                   "tilt_deg": 2}, "water": {"n_water": 1.34}}


def _calibrated(args) -> list:
    """One calibration of the exact ``views`` plus Gaussian pixel noise drawn with ``seed``: the compared
    parameters (d in mm, tilt in deg, n_water)."""
    views, seed = args
    rng = np.random.default_rng(seed)
    noisy = [StereoView(name=v.name, ids=v.ids, object_points=v.object_points,
                        left=v.left + rng.normal(0, PIXEL_SIGMA, v.left.shape),
                        right=v.right + rng.normal(0, PIXEL_SIGMA, v.right.shape)) for v in views]
    facts = tuple(HousingFacts(glass_thickness_m=c.port.glass_thickness_m, n_glass=c.port.n_glass,
                               n_water=c.port.n_water, initial_distance_m=c.port.interface_distance_m)
                  for c in (RIG.left, RIG.right))
    p = calibrate_refractive(RIG.left.pinhole, RIG.right.pinhole, RIG.R, RIG.T, noisy, facts,
                             estimate_water=True).parameters
    return [p["left.interface_distance_m"][0] * 1e3, p["right.interface_distance_m"][0] * 1e3,
            p["left.tilt_deg"][0], p["right.tilt_deg"][0], p["n_water"][0]]


@pytest.fixture(scope="module")
def scatter() -> dict:
    """Sample standard deviation of each compared parameter over REPEATS noisy calibrations (2 processes)."""
    views = simulated_views(RIG, WATER.poses(RIG, BOARD))
    spawn = multiprocessing.get_context("spawn")  # fresh workers with one BLAS thread each: faster on 2 cores
    with mock.patch.dict(os.environ, ONE_THREAD), ProcessPoolExecutor(2, mp_context=spawn) as pool:
        estimates = np.array(list(pool.map(_calibrated, [(views, SEED + k) for k in range(REPEATS)])))
    return dict(zip(COMPARED, estimates.std(axis=0, ddof=1)))


def ratios(plan, scatter) -> dict:
    return {k: scatter[k] / plan.sigmas[k] for k in COMPARED}


def test_predicted_sigmas_match_the_scatter_of_repeated_calibrations(scatter):
    plan = predict_calibration(RIG, BOARD, water=WATER, pixel_sigma=PIXEL_SIGMA, estimate_water=True)
    r = ratios(plan, scatter)
    assert all(0.75 <= v <= 1.25 for v in r.values()), r


@pytest.mark.parametrize("wrong", [{"pixel_sigma": PIXEL_SIGMA / 2}, {"free_extrinsics": True}])
def test_a_wrong_prediction_falls_outside(scatter, wrong):
    """The acceptance can fail: predictions for another noise level or another calibration do."""
    plan = predict_calibration(RIG, BOARD, water=WATER, estimate_water=True, **{"pixel_sigma": PIXEL_SIGMA, **wrong})
    r = ratios(plan, scatter)
    assert any(not 0.75 <= v <= 1.25 for v in r.values()), r


def sigma_d(plan) -> float:
    return max(plan.sigmas["left.interface_distance_mm"], plan.sigmas["right.interface_distance_mm"])


def test_closer_boards_and_more_in_air_views_pin_the_port_down():
    near = predict_calibration(RIG, water=PlannedViews(15, (1.2, 1.6), seed=2), pixel_sigma=PIXEL_SIGMA)
    far = predict_calibration(RIG, water=PlannedViews(15, (2.1, 2.5), seed=2), pixel_sigma=PIXEL_SIGMA)
    assert sigma_d(near) < 0.6 * sigma_d(far)
    few, many = (predict_calibration(RIG, water=WATER, air=PlannedViews(n, (0.8, 1.3), seed=1),
                                     pixel_sigma=PIXEL_SIGMA) for n in (6, 18))
    assert few.method == many.method == "joint" and "left.fx" in few.sigmas
    assert sigma_d(many) < 0.8 * sigma_d(few)
    assert many.sigmas["left.cx"] < 0.7 * few.sigmas["left.cx"]
    assert all(0 < s < 5 for s in near.length_sigma_mm.values()), near.length_sigma_mm  # mm


def test_the_plan_rig_carries_its_covariance():
    plan = predict_calibration(RIG, water=WATER, pixel_sigma=PIXEL_SIGMA)
    names, C = calibration_covariance(plan.rig)
    assert names == plan.names and np.allclose(C, plan.covariance)
    assert plan.sigmas["left.interface_distance_mm"] == pytest.approx(np.sqrt(C[2, 2]) * 1e3)
    back = StereoRig.from_dict(json.loads(json.dumps(plan.rig.to_dict())))
    assert calibration_covariance(back)[0] == names


def test_recommend_reaches_a_reachable_target_and_says_when_it_cannot():
    plan = predict_calibration(RIG, water=WATER, pixel_sigma=PIXEL_SIGMA)
    target = 0.5 * sigma_d(plan)
    rec = recommend(RIG, target_d_mm=target, pixel_sigma=PIXEL_SIGMA, max_views=30)
    assert rec.reached and rec.sigma_d_mm[-1] <= target and "<=" in rec.advice
    assert len(rec.depths_m) <= 30 and np.all(np.diff(rec.sigma_d_mm) <= 1e-12)
    assert set(rec.depths_m) <= {0.6, 0.8, 1.0, 1.3, 1.6, 2.0, 2.5, 3.0}
    more = recommend(RIG, target_d_mm=target, water=WATER, pixel_sigma=PIXEL_SIGMA, max_views=30)
    assert more.start_sigma_d_mm == pytest.approx(sigma_d(plan), rel=1e-4)  # the prior is negligible
    hopeless = recommend(RIG, target_d_mm=0.001, pixel_sigma=PIXEL_SIGMA, max_views=5)
    assert not hopeless.reached and len(hopeless.depths_m) == 5 and "not reached" in hopeless.advice


@pytest.mark.parametrize("make, field", [
    (lambda: PlannedViews(0, (1.0, 2.0)), "count"),
    (lambda: PlannedViews(5, (2.0, 1.0)), "depth range"),
    (lambda: PlannedViews(5, (0.0, 1.0)), "depth range"),
    (lambda: PlannedViews(5, (1.0, 2.0), 80.0), "max tilt"),
    (lambda: predict_calibration(RIG, water=PlannedViews(2, (1.0, 2.0))), "underwater views count"),
    (lambda: predict_calibration(RIG, water=WATER, pixel_sigma=0.0), "pixel sigma"),
    (lambda: recommend(RIG, target_d_mm=0.0), r"target sigma\(d\)"),
    (lambda: recommend(RIG, target_d_mm=1.0, max_views=0), "max views"),
    (lambda: recommend(RIG, target_d_mm=1.0, depths_m=(0.1,)), "candidate depths"),
])
def test_bad_input_names_the_field(make, field):
    with pytest.raises(ValueRangeError, match=field):
        make()


def test_a_rig_without_housings_is_refused():
    air = StereoRig(left=RefractiveCamera(pinhole=RIG.left.pinhole), right=RefractiveCamera(pinhole=RIG.right.pinhole),
                    R=RIG.R, T=RIG.T)
    with pytest.raises(CalibrationError, match="no flat port"):
        predict_calibration(air, water=WATER)


def run_cli(*args) -> int:
    parser = argparse.ArgumentParser()
    add_plan_calibration(parser.add_subparsers(dest="command", required=True))
    parsed = parser.parse_args(["plan-calibration", *map(str, args)])
    return parsed.func(parsed)


def test_command_line(tmp_path, capsys):
    design = tmp_path / "design.json"
    design.write_text(json.dumps(DESIGN))
    out = tmp_path / "plan.json"
    t0 = time.perf_counter()
    assert run_cli("--design", design, "--water", 12, 1.0, 2.0, 40, "--pixel-sigma", 0.2, "--target-d-mm", 2.0,
                   "--max-views", 10, "--out", out) == 0
    assert time.perf_counter() - t0 < 20
    text = capsys.readouterr().out
    assert "left.interface_distance_mm" in text and "500 mm bar" in text and "recommended underwater boards" in text
    data = json.loads(out.read_text())
    assert data["kind"] == "uw-stereo calibration plan" and data["prediction"]["method"] == "two-step"
    assert data["prediction"]["parameters"]["left.interface_distance_mm"]["value"] == pytest.approx(40.0)
    assert calibration_covariance(StereoRig.from_dict(data["rig"])) is not None
    with pytest.raises(UWStereoError, match="already exists"):
        run_cli("--design", design, "--water", 12, 1.0, 2.0, 40, "--out", out)
    with pytest.raises(ValueRangeError, match="--water N"):
        run_cli("--design", design, "--water", 2.5, 1.0, 2.0, 40)
    with pytest.raises(ValueRangeError, match="--air: views depth range"):
        run_cli("--design", design, "--water", 12, 1.0, 2.0, 40, "--air", 10, 1.2, 0.5, 40)
    with pytest.raises(ValueRangeError, match="--board"):
        run_cli("--design", design, "--water", 12, 1.0, 2.0, 40, "--board", "scalebar:500")
    with pytest.raises(UWStereoError, match="--target-d-mm"):
        run_cli("--design", design)
