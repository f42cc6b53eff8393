"""The calibration pipeline's checks of the input, before any adjustment."""

import numpy as np
import pytest

from uw_stereo_addon.calibration.pipeline import calibrate_sets
from uw_stereo_addon.calibration.refractive import HousingFacts
from uw_stereo_addon.errors import CalibrationError
from uw_stereo_addon.imaging.imagesets import read_stereo_set
from uw_stereo_addon.imaging.targets import parse_target
from uw_stereo_addon.rectification.images import write_image

FACTS = (HousingFacts(glass_thickness_m=0.01, n_glass=1.5, n_water=1.34),) * 2


def charuco_set(folder, spec="charuco:7x5:50", pairs=2):
    board = parse_target(spec).cv2_board()
    image = board.generateImage((1000, 720), marginSize=60)
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True)
        for k in range(pairs):
            write_image(folder / side / f"{k}.png", np.roll(image, 10 * k, axis=1))
    return read_stereo_set(folder)


def test_swapped_columns_and_rows_are_detected_and_named(tmp_path):
    images = charuco_set(tmp_path / "set")
    with pytest.raises(CalibrationError, match=r"found in none .* it IS found as charuco:7x5:50: the spec has "
                                               r"columns and rows swapped"):
        calibrate_sets(images, images, parse_target("charuco:5x7:50"), FACTS, processes=1)


def test_a_board_never_found_says_what_to_check(tmp_path):
    images = charuco_set(tmp_path / "set")
    with pytest.raises(CalibrationError, match="chessboards count INNER corners"):
        calibrate_sets(images, images, parse_target("charuco:9x6:50"), FACTS, processes=1)
