"""Dome ports against truth the product did not compute (issue 15): the dome sample's Cycles renders
(sample_projects/dome_port_pair: 20 in-air board pairs taken through the domes, 16 underwater, 6
pairs of a 500 mm bar at 0.8-3 m; 800x600) were made from the rig in its truth.json (both domes
decentred: (1.5, -1.0, -5.0) and (-1.2, 0.5, 3.0) mm, radius 50 mm). The CLI calibrates them as a
user would (``--dome-radius-mm 50 50 --air-housings``); the decentrings and the bars measured from
their detected ends are compared with that truth, and a deliberately wrong housing must fail.
"""

import json

import numpy as np
import pytest
from conftest import REPO
from test_calibration_truth import bar_errors_pct, cli

from uw_stereo_addon import StereoRig

SAMPLE = REPO / "sample_projects" / "dome_port_pair"
TRUTH_RIG = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])
FACTS = {"--glass-thickness-mm": ("7", "6"), "--n-glass": ("1.492", "1.492"), "--dome-radius-mm": ("50", "50")}
#: limits (mm) on the decentring error, lateral and axial: the issue's (measured on these renders: 0.03-0.07
#: lateral, 0.31-0.33 axial, each about 1 sigma)
LATERAL_MM, AXIAL_MM = 0.2, 0.5


def calibrate(out, facts, *extra):
    args = ["calibrate", "--air", SAMPLE / "air", "--water", SAMPLE / "water", "--target", "chessboard:9x6:60",
            "--temperature", 15, "--salinity", 35, "--wavelength", 550, "--out", out, *extra]
    for flag, values in facts.items():
        args += [flag, *values]
    printed = cli(*args).stdout
    assert "in-air views: through the housings" in printed
    return StereoRig.load_json(out / "rig.json"), json.loads((out / "report.json").read_text())


def check(rig, report, bars_pct) -> None:
    """The decentrings within LATERAL_MM / AXIAL_MM and 3 sigma, the bars within 0.1 % mean."""
    for side in ("left", "right"):
        got, true = getattr(rig, side).port.centre_m * 1e3, getattr(TRUTH_RIG, side).port.centre_m * 1e3
        sigma = [report["underwater"]["parameters"][f"{side}.centre_{a}_m"]["sigma"] * 1e3 for a in "xyz"]
        err = got - true
        assert np.all(np.abs(err[:2]) <= LATERAL_MM) and abs(err[2]) <= AXIAL_MM, (side, err)
        assert np.all(np.abs(err) <= 3 * np.asarray(sigma) + 0.05), (side, err, sigma)
    assert np.mean(bars_pct) <= 0.1, bars_pct


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("dome") / "calibration"
    rig, report = calibrate(out, FACTS, "--air-housings")
    return out, rig, report


def test_dome_decentring_and_bars_against_the_renders_truth(calibrated, tmp_path):
    out, rig, report = calibrated
    check(rig, report, bar_errors_pct(out / "rig.json", tmp_path, SAMPLE))
    assert report["underwater"]["in_air_views"] == "through the housings"


def test_a_wrong_dome_radius_fails_the_same_check(tmp_path):
    """Mutation: the domes given as 40 mm instead of 50 mm. The images fix decentring / radius, so
    the decentring comes out ~20 % short and the check must fail."""
    out = tmp_path / "wrong"
    rig, report = calibrate(out, FACTS | {"--dome-radius-mm": ("40", "40")}, "--air-housings")
    with pytest.raises(AssertionError):
        check(rig, report, bar_errors_pct(out / "rig.json", tmp_path, SAMPLE))
