"""What each broken rig file is told, to the field (found by mutation testing: scripts/mutation_score.py)."""

import json

import numpy as np
import pytest

from uw_stereo_addon import RefractiveCamera, RigFileError, StereoRig
from uw_stereo_addon.geometry.camera import CameraModelError
from uw_stereo_addon.geometry.examples import example_rig


def broken(edit, housing="thick_far"):
    d = json.loads(json.dumps(example_rig(housing).to_dict()))
    edit(d)
    return d


def _set(path, value):
    def edit(d):
        node = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return edit


def _drop(path):
    def edit(d):
        node = d
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return edit


CASES = [
    (_drop(["schema_version"]), r"^schema_version: missing field$"),
    (_set(["schema_version"], 3), r"^schema_version: this version of uw-stereo reads rig files of schema_version 1 or 2, "
                                  r"the file has 3$"),
    (_set(["kind"], "uw_stereo.project"), r"^kind: expected 'uw_stereo.rig', got 'uw_stereo.project' \(is this a rig"),
    (_drop(["right_from_left"]), r"^right_from_left: missing field$"),
    (_drop(["right_from_left", "R"]), r"^right_from_left\.R: missing field$"),
    (_set(["right_from_left", "T_m"], [0.1, "x", 0.0]), r"^right_from_left\.T_m: expected numbers of shape \(3,\), got"),
    (_set(["right_from_left", "T_m"], [0.1, 1e400, 0.0]), r"^right_from_left\.T_m: contains NaN or infinite values$"),
    (_set(["right_from_left", "T_m"], [0.1, 10**400, 0.0]), r"^right_from_left\.T_m: holds a number too large"),
    (_set(["right_from_left", "T_m"], [0.1, 0.0]), r"^right_from_left\.T_m: expected shape \(3,\), got \(2,\)$"),
    (_set(["metadata"], [1]), r"^metadata: expected a JSON object$"),
    (_drop(["left"]), r"^left: missing field$"),
    (_drop(["right", "image_size_px"]), r"^right\.image_size_px: missing field$"),
    (_set(["left", "image_size_px"], [0, 1200]), r"^left\.image_size_px: expected \[width, height\] positive integers"),
    (_set(["left", "image_size_px"], [1600, True]), r"^left\.image_size_px: expected \[width, height\] positive"),
    (_drop(["left", "distortion"]), r"^left\.distortion: missing field$"),
    (_drop(["left", "distortion", "model"]), r"^left\.distortion\.model: missing field$"),
    (_drop(["left", "distortion", "coefficients"]), r"^left\.distortion\.coefficients: missing field$"),
    (_set(["left", "distortion", "coefficients"], 0.1), r"^left\.distortion\.coefficients: expected a list of numbers$"),
    (_drop(["left", "port"]), r"^left\.port: missing field$"),
    (_drop(["left", "port", "type"]), r"^left\.port\.type: missing field$"),
    (_set(["left", "port", "type"], "fisheye"), r"^left\.port\.type: rig files of schema_version 2 have 'flat' or "
                                                r"'dome' ports, got 'fisheye'$"),
    (_set(["left", "port", "normal"], [0.0, 0.0]), r"^left\.port\.normal: expected shape \(3,\), got \(2,\)$"),
]


@pytest.mark.parametrize("edit, match", CASES, ids=[m[1:40] for _, m in CASES])
def test_each_broken_field_is_named(edit, match):
    with pytest.raises(RigFileError, match=match):
        StereoRig.from_dict(broken(edit))


def test_other_top_levels_and_derived_ports():
    with pytest.raises(RigFileError, match=r"^rig: expected a JSON object at the top level$"):
        StereoRig.from_dict([1, 2])
    d = example_rig("tank").to_dict()
    d["left"]["port"] = example_rig("thick_far").left.port.to_dict()
    with pytest.raises(RigFileError, match=r"^left\.port: must be null in a rig with a shared interface \(the port is "
                                           r"derived from it\)$"):
        StereoRig.from_dict(d)
    d = example_rig("thick_far").to_dict()
    del d["kind"]
    del d["metadata"]
    rig = StereoRig.from_dict(d)  # both may be left out
    assert rig.metadata == {}
    one_pixel = broken(_set(["left", "image_size_px"], [1, 1]))
    one_pixel["left"]["K"] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert StereoRig.from_dict(one_pixel).left.image_size == (1, 1)


def test_a_camera_equals_only_a_camera_with_the_same_housing():
    rig = example_rig("thick_far")
    bare = RefractiveCamera(pinhole=rig.left.pinhole)
    assert bare.equals(RefractiveCamera(pinhole=rig.left.pinhole))
    assert not bare.equals(rig.left) and not rig.left.equals(bare)
    assert rig.left.equals(RefractiveCamera(pinhole=rig.left.pinhole, port=rig.left.port))
    assert not rig.left.equals("left")


def test_a_scaled_pinhole_keeps_pixel_centres_where_they_were():
    p = example_rig("thick_far").left.pinhole
    half = p.scaled(0.5)
    # OpenCV pixel centres: x' + 0.5 = (x + 0.5) * factor
    assert half.cx == pytest.approx((p.cx + 0.5) * 0.5 - 0.5, abs=1e-12)
    assert half.cy == pytest.approx((p.cy + 0.5) * 0.5 - 0.5, abs=1e-12)
    assert half.fx == pytest.approx(p.fx * 0.5) and np.array_equal(half.dist, p.dist)
    assert p.scaled(0.5).scaled(2.0).K == pytest.approx(p.K, abs=1e-12)
    w, h = p.image_size
    with pytest.raises(CameraModelError, match=rf"^scaled: {w}x{h} px times 0.123 is not a whole number of pixels$"):
        p.scaled(0.123)
