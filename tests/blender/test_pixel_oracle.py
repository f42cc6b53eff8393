"""The per-pixel oracle (operators/pixel_oracle.py): Cycles against RefractiveCamera.project at
every pixel of a plane that emits its own coordinates, through every housing type, and a housing
built wrong FAILS it.

At 800x600 (half the example rigs) the agreement is 0.00012-0.00018 px RMS at every pixel
(measured), so the limit is :data:`LIMIT_RMS_PX`, 10x above that; the mutants below (0.5 mm in a
port's distance or thickness, 0.02 in an index, a dome centre 0.5 mm off) are 0.011-0.04 px RMS
against the true model (benchmarks/pixel_oracle.py prints each), 5x or more above the limit. The
dome's caps let 0.3-2e-4 of the pixels through a triangle edge (Cycles' intersection is not watertight;
single pixels 0.005-15 px off): counted and bounded, not in the RMS. Lens distortion is not seen here
(renders apply it after Cycles); tests/blender/test_oracle.py covers it on detected corners.
"""

import numpy as np
import pytest
from conftest import bpy, core, extension

examples = core("geometry.examples")
ALL_HOUSINGS = sorted(examples.HOUSINGS) + sorted(examples.DOME_HOUSINGS) + sorted(examples.INTERFACES)

SCALE = 0.5
LIMIT_RMS_PX = 0.002
LIMIT_P999_PX = 0.001  # of every pixel's error, cracks included
CRACKS_AT_MOST = 5e-4  # of the pixels, domes only (measured 0.3-1.9e-4)


#: a plane 1.6 m ahead, tilted 20 deg about x and -15 deg about y: depths about 1.2-2.1 m
PLANE = dict(depth_m=1.6, tilt_x_deg=20.0, tilt_y_deg=-15.0, offset_x_m=0.1)


def oracle_figures(built, truth, sides=("Left", "Right")) -> dict:
    oracle = extension("pixel_oracle")
    return oracle.check_rig(bpy.context.scene, built, truth, oracle.plane_pose(**PLANE), sides=sides)


@pytest.mark.parametrize("housing", ALL_HOUSINGS)
def test_every_pixel_agrees(addon, housing):
    rig = examples.example_rig(housing).scaled(SCALE)
    for side, f in oracle_figures(rig, rig).items():
        W, H = getattr(rig, side.lower()).image_size
        assert f["pixels"] >= 0.95 * W * H, (side, f)  # the plane fills the image
        assert f["rms"] <= LIMIT_RMS_PX and f["p999"] <= LIMIT_P999_PX, (housing, side, f)
        dome = getattr(rig, side.lower()).port is not None and getattr(rig, side.lower()).port.kind == "dome"
        assert f["cracks"] <= (CRACKS_AT_MOST * f["pixels"] if dome else 0), (housing, side, f)


@pytest.mark.parametrize("housing, attribute, delta", extension("pixel_oracle").MUTANTS)
def test_a_housing_built_wrong_fails(addon, housing, attribute, delta):
    truth = examples.example_rig(housing).scaled(SCALE)
    built = extension("pixel_oracle").built_wrong(truth, attribute, delta)
    f = oracle_figures(built, truth, sides=("Left",))["Left"]
    assert f["rms"] > 5 * LIMIT_RMS_PX, (housing, attribute, delta, f)
