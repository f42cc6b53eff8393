"""Real data (issue 15): one camera in a dome-port housing, a chessboard in air (dome on) and underwater.

The set (``$UWSTEREO_REAL_DATA/uw_dome_port_sixer51``, never copied into the repo; SOURCE.md there):
22 in-air and 25 underwater 1440x1080 images, an 8x6-corner 30 mm board, dome radii 43.552 / 47.302 mm.
Truth the product did not compute: the images themselves (held-out corners) and the owner's own
estimate of the decentring. What limits it: the boards span only ~25 cm in distance and the dome is
nearly centred, so a pinhole fitted underwater absorbs it almost as well (0.222 against 0.234 px); the
images determine decentring / radius (a dome radius 2x wrong gives 2x the decentring at the same RMS),
so the radius is the user's fact, as for the flat port's glass. The benchmark (benchmarks/dome_real.py)
prints the whole table.

Each check also runs on a deliberately broken model and must FAIL there.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from dome_real import FACTS, OWNER_OFFSET_M, pinhole_underwater, views  # noqa: E402

from uw_stereo_addon.calibration.single import calibrate_single, held_out_rms  # noqa: E402

pytest.importorskip("cv2")


@pytest.fixture(scope="module")
def dome_set():
    root = Path(os.environ.get("UWSTEREO_REAL_DATA", "")) / "uw_dome_port_sixer51"
    if not os.environ.get("UWSTEREO_REAL_DATA") or not root.is_dir():
        pytest.skip("UWSTEREO_REAL_DATA is not set to the real-data folder (../shared/data)")
    return views(root.parent)


@pytest.fixture(scope="module")
def calibrated(dome_set):
    air, water, size, target = dome_set
    return calibrate_single(air, water, size, target, FACTS, air_housings=True)


def centre_mm(camera) -> np.ndarray:
    return np.asarray(camera.port.centre_m) * 1e3


def test_every_board_is_found(dome_set):
    air, water, _, _ = dome_set
    assert (len(air), len(water)) == (22, 25)
    assert all(len(v.ids) == 48 for v in air + water)


def test_dome_model_explains_the_underwater_images(dome_set, calibrated):
    """The refractive dome, with the in-air intrinsics FIXED and only 3 decentring parameters (plus
    the board poses), fits the underwater corners as well as the in-air ones (measured 0.234 against
    0.250 px) and within 10 % of a pinhole with all 9 intrinsics refitted underwater (0.222 px)."""
    _, water, size, _ = dome_set
    rms = calibrated.refractive.rms_px
    assert rms <= calibrated.air_rms_px, (rms, calibrated.air_rms_px)
    assert rms <= 1.1 * pinhole_underwater(water, size).rms_px


def check_held_out(camera, views_, limit_px) -> float:
    rms = held_out_rms(camera, views_)[0]
    assert rms <= limit_px, rms
    return rms


def test_half_calibrated_model_predicts_the_other_half(dome_set):
    """Calibrated on the even underwater images, the odd ones' corners are predicted with only each
    board's pose free to within the in-air RMS (measured 0.237 against 0.250 px). Mutations: the
    decentring flipped, and a centred dome (the in-air pinhole underwater), must fail the same limit."""
    air, water, size, target = dome_set
    half = calibrate_single(air, water[0::2], size, target, FACTS, air_housings=True)
    limit = half.air_rms_px
    check_held_out(half.camera, water[1::2], limit)
    port = half.camera.port
    for broken in (-port.centre_m, np.zeros(3)):
        camera = dataclasses.replace(half.camera, port=dataclasses.replace(port, centre_m=broken))
        with pytest.raises(AssertionError):
            check_held_out(camera, water[1::2], limit)


def test_decentring_next_to_the_owners_estimate(calibrated):
    """The lens sits a few mm in front of the dome centre, as the owner found (about (0, 0.08, -7.2)
    mm, from a log cut short and 109 in-air images): ours is (1.4, -1.4, -5.1) +- (0.3, 0.3, 0.5) mm.
    Limits: axial within 2.5 mm of the owner's, lateral within 2 mm, sigmas below 1 mm."""
    c = centre_mm(calibrated.camera)
    owner = np.asarray(OWNER_OFFSET_M) * 1e3
    assert abs(c[2] - owner[2]) < 2.5, c
    assert np.all(np.abs(c[:2] - owner[:2]) < 2.0), c
    sig = [calibrated.refractive.parameters[f"left.centre_{a}_m"][1] * 1e3 for a in "xyz"]
    assert max(sig) < 1.0, sig
