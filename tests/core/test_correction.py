"""Correction to virtual pinhole views, rectification, maps, and the images written from them."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.geometry.refractive import RefractiveCamera
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import ImageSetError, load_image, read_stereo_set, single_pair
from uw_stereo_addon.io.files import OutputExistsError
from uw_stereo_addon.rectification.correction import (
    CorrectionError,
    map_interpolation_error,
    rectification_from_dict,
    rectify,
    residual_map,
    virtual_camera,
)
from uw_stereo_addon.rectification.images import StereoMaps, correct_set, write_image

HOUSINGS = ("thin_close", "thick_far", "tilted")


def scene_points(rig, rng, n=5000, near=0.5, far=4.0):
    """Points seen by both cameras, their exact pixels."""
    X = rng.uniform([-1, -0.8, near], [1, 0.8, far], (n, 3))
    X[:, :2] *= X[:, 2:] / 2
    pl, pr = rig.left.project(X), rig.right.project(rig.right_from_left(X))
    ok = pl.valid & pr.valid
    return X[ok], pl.pixels[ok], pr.pixels[ok]


def in_air(rig):
    return StereoRig(left=RefractiveCamera(pinhole=rig.left.pinhole), right=RefractiveCamera(pinhole=rig.right.pinhole),
                     R=rig.R, T=rig.T)


@pytest.mark.parametrize("housing", HOUSINGS)
@pytest.mark.parametrize("centre", ["best-fit", "camera"])
def test_maps_are_exact_inverses(housing, centre, rng):
    rect = rectify(example_rig(housing), (0.5, 4.0), centre=centre)
    px = rng.uniform([0, 0], [1599, 1199], (3000, 2))
    for view in (rect.left, rect.right):
        out = view.from_original(px)
        back = view.to_original(out)
        ok = np.all(np.isfinite(back), axis=-1)
        assert ok.mean() > 0.95
        np.testing.assert_allclose(back[ok], px[ok], atol=1e-8)


@pytest.mark.parametrize("housing", HOUSINGS)
def test_points_at_the_reference_depth_are_rectified_exactly(housing, rng):
    rig = example_rig(housing)
    rect = rectify(rig, (0.5, 4.0))
    z = rect.left.reference_depth_m
    X = np.column_stack([rng.uniform(-0.3, 0.3, 500), rng.uniform(-0.2, 0.2, 500), np.full(500, z)])
    view = rect.left
    np.testing.assert_allclose(view.from_original(rig.left.project(X).pixels), view.project(X), atol=1e-8)


def test_vertical_disparity_thin_port_and_in_air_model(rng):
    """Exact correspondences at 0.5-4 m: tiny vertical disparity after correction with a port at the
    lens; the in-air pinhole model (uncorrected) leaves pixels of it ([1] Fig. 10 vs 11)."""
    rig = example_rig("thin_close")
    _, pl, pr = scene_points(rig, rng)
    for rect, limit in ((rectify(rig, (0.5, 4.0)), 0.05), (rectify(in_air(rig), (0.5, 4.0), require_housings=False), None)):
        vd = np.abs(rect.left.from_original(pl)[:, 1] - rect.right.from_original(pr)[:, 1])
        if limit is None:
            assert np.median(vd) > 1.0
        else:
            assert np.median(vd) < limit


def test_best_fit_centre_beats_the_camera_centre():
    rig = example_rig("thick_far")
    worst = {c: np.nanmax(residual_map(virtual_camera(rig.left, (0.5, 4.0), centre=c), (0.5, 4.0)))
             for c in ("best-fit", "camera")}
    assert worst["best-fit"] < worst["camera"] / 3
    # the residual vanishes as the range shrinks to the reference depth
    narrow = virtual_camera(rig.left, (0.999, 1.001))
    assert np.nanmax(residual_map(narrow, (0.999, 1.001))) < 0.01


def test_virtual_camera_keeps_scale_and_principal_point():
    rig = example_rig("thick_far")
    view = virtual_camera(rig.left, (0.5, 4.0))
    pin = rig.left.pinhole
    centre = view.from_original(np.array([[pin.cx, pin.cy], [pin.cx + 10, pin.cy], [pin.cx, pin.cy + 10]]))
    np.testing.assert_allclose(centre[0], [pin.cx, pin.cy], atol=1e-9)
    steps = np.linalg.norm(centre[1:] - centre[0], axis=1)
    np.testing.assert_allclose(steps, 10.0, rtol=0.01)
    assert view.K[0, 0] / view.K[1, 1] == pytest.approx(pin.fx / pin.fy)


def test_interpolated_maps_match_the_exact_map():
    rect = rectify(example_rig("tilted"), (0.5, 4.0))
    maps = rect.left.maps()
    assert maps[0].shape == (1200, 1600) and maps[0].dtype == np.float32
    assert map_interpolation_error(rect.left, maps) < 1e-3


def test_remapped_image_samples_the_original_at_the_mapped_pixels(rng):
    rig = example_rig("thin_close").scaled(0.25)
    rect = rectify(rig, (0.5, 4.0))
    w, h = rig.left.image_size
    yy, xx = np.mgrid[0:h, 0:w]
    image = (xx * 0.5 + yy * 0.25).astype(np.float32)  # linear: bilinear sampling is exact
    out = StereoMaps(rect).remap("left", image)
    mx, _ = rect.left.maps()
    px = rng.uniform([20, 20], [w - 20, h - 20], (300, 2))
    ij = np.round(px).astype(int)
    src = rect.left.to_original(ij.astype(float))
    mapped = mx[ij[:, 1], ij[:, 0]] >= 0  # the map leaves out a band next to where the lens sees nothing
    assert mapped.mean() > 0.9
    inside = np.all((src > 1) & (src < [w - 2, h - 2]), axis=-1) & mapped
    expected = src[inside, 0] * 0.5 + src[inside, 1] * 0.25
    np.testing.assert_allclose(out[ij[inside, 1], ij[inside, 0]], expected, atol=0.75 / 32 + 1e-3)


def test_rectification_file_round_trip():
    rect = rectify(example_rig("tilted"), (0.6, 3.0), centre="camera", alpha=0.5)
    again = rectification_from_dict(json.loads(json.dumps(rect.to_dict())))
    px = np.array([[100.0, 200.0], [800.0, 600.0], [1500.0, 1100.0]])
    for side in ("left", "right"):
        np.testing.assert_array_equal(again.view(side).to_original(px), rect.view(side).to_original(px))
    assert again.rig.equals(rect.rig) and again.centre == "camera"
    with pytest.raises(CorrectionError, match="rectification"):
        rectification_from_dict({"kind": "something else"})
    bad = rect.to_dict()
    del bad["left"]["K"]
    with pytest.raises(CorrectionError, match="missing or bad field"):
        rectification_from_dict(bad)


@pytest.mark.parametrize("depths, message", [((0.0, 1.0), "0 < near < far"), ((2.0, 1.0), "0 < near < far"),
                                             ((float("nan"), 1.0), "0 < near < far"), ((0.05, 1.0), "not in the water"),
                                             (("a", 1.0), "two numbers")])
def test_bad_distance_ranges(depths, message):
    with pytest.raises(CorrectionError, match=message):
        rectify(example_rig("thick_far"), depths)


def test_rig_without_housings_is_refused():
    with pytest.raises(CorrectionError, match="no housing on the left camera"):
        rectify(example_rig("air"), (0.5, 4.0))
    with pytest.raises(CorrectionError, match="centre"):
        rectify(example_rig("thin_close"), (0.5, 4.0), centre="middle")


def write_textured_set(folder, rig, rng, names=("a.png", "b.png")):
    w, h = rig.left.image_size
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True)
        for name in names:
            write_image(folder / side / name, (rng.random((h, w, 3)) * 255).astype(np.uint8))
    return read_stereo_set(folder)


def test_correct_set_writes_everything_and_never_overwrites(tmp_path, rng):
    rig = example_rig("thick_far").scaled(0.25)
    stereo_set = write_textured_set(tmp_path / "in", rig, rng)
    before = {p: p.read_bytes() for p in (tmp_path / "in").rglob("*.png")}
    out = tmp_path / "out"
    done = []
    summary = correct_set(rig, stereo_set, out, depth_range_m=(0.5, 4.0),
                          progress=lambda k, n, name: done.append((k, n, name)))
    assert done == [(1, 2, "a.png"), (2, 2, "b.png")] and summary["pairs_written"] == ["a.png", "b.png"]
    for name in ("rectification.json", "correction.json", "residuals.png", "preview.png", "left/a.png", "right/b.png"):
        assert (out / name).is_file(), name
    image = load_image(out / "left" / "a.png")
    assert image.shape == (300, 400, 3) and image.dtype == np.uint8
    preview = load_image(out / "preview.png")  # a figure of the first pair (axes, lines), not the raw pair
    assert preview.ndim == 3 and preview.shape[:2] != (300, 800) and preview.shape[1] > 800
    assert summary["residual_px"]["left"]["max_px"] > summary["residual_px"]["left"]["p95_px"] > 0
    rect = rectification_from_dict(json.loads((out / "rectification.json").read_text()))
    assert rect.rig.equals(rig)
    with pytest.raises(CorrectionError, match="exist already"):
        correct_set(rig, stereo_set, out, depth_range_m=(0.5, 4.0))
    correct_set(rig, stereo_set, out, depth_range_m=(0.5, 4.0), overwrite=True)
    with pytest.raises(CorrectionError, match="holds the input images"):
        correct_set(rig, stereo_set, tmp_path / "in", depth_range_m=(0.5, 4.0), overwrite=True)
    assert {p: p.read_bytes() for p in (tmp_path / "in").rglob("*.png")} == before
    stopped = correct_set(rig, stereo_set, tmp_path / "stopped", depth_range_m=(0.5, 4.0), should_stop=lambda: True)
    assert stopped["cancelled"] and stopped["pairs_written"] == []


def test_pairs_whose_outputs_would_collide_are_refused_before_any_work(tmp_path, rng):
    """0000.png and 0000.jpg in one set would write one rectified 0000.png: refused, nothing written."""
    rig = example_rig("thick_far").scaled(0.25)
    stereo_set = write_textured_set(tmp_path / "in", rig, rng, names=("0000.png", "0000.jpg", "0001.png"))
    assert len(stereo_set) == 3
    with pytest.raises(ImageSetError, match="0000.jpg and 0000.png would both write outputs named 0000"):
        correct_set(rig, stereo_set, tmp_path / "out", depth_range_m=(0.5, 4.0), overwrite=True)
    assert not (tmp_path / "out").exists()


def test_correct_set_refuses_other_image_sizes(tmp_path, rng):
    rig = example_rig("thick_far").scaled(0.25)
    stereo_set = write_textured_set(tmp_path / "in", rig.scaled(0.5), rng)
    with pytest.raises(CorrectionError, match="the images are 200x150 px, the calibration is for 400x300 px"):
        correct_set(rig, stereo_set, tmp_path / "out", depth_range_m=(0.5, 4.0))
    assert not (tmp_path / "out").exists()


def test_write_image_is_atomic_and_refuses_to_overwrite(tmp_path):
    path = write_image(tmp_path / "x.png", np.zeros((4, 4), np.uint8))
    with pytest.raises(OutputExistsError):
        write_image(path, np.ones((4, 4), np.uint8))
    assert load_image(path).max() == 0
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"]


def test_cli_correct_pair_and_errors(tmp_path, rng):
    rig = example_rig("thin_close").scaled(0.25)
    rig_file = rig.save_json(tmp_path / "rig.json")
    stereo_set = write_textured_set(tmp_path / "in", rig, rng, names=("p.png",))
    run = [sys.executable, "-m", "uw_stereo_addon", "correct", "--rig", str(rig_file)]
    ok = subprocess.run(run + ["--left", str(stereo_set.left_paths[0]), "--right", str(stereo_set.right_paths[0]),
                               "--range", "0.6", "3", "--out", str(tmp_path / "out")],
                        cwd=REPO, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert "wrote 1 rectified pair(s)" in ok.stdout and (tmp_path / "out" / "left" / "p.png").is_file()
    bad = subprocess.run(run + ["--set", str(tmp_path / "in"), "--range", "3", "1", "--out", str(tmp_path / "o2")],
                         cwd=REPO, capture_output=True, text=True)
    assert bad.returncode == 2 and "0 < near < far" in bad.stderr
    air = example_rig("air").scaled(0.25).save_json(tmp_path / "air.json")
    bad = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "correct", "--rig", str(air), "--set",
                          str(tmp_path / "in"), "--out", str(tmp_path / "o3")], cwd=REPO, capture_output=True, text=True)
    assert bad.returncode == 2 and "no housing" in bad.stderr


def test_single_pair_errors(tmp_path):
    from uw_stereo_addon.imaging.imagesets import ImageSetError

    a = write_image(tmp_path / "a.png", np.zeros((10, 20), np.uint8))
    b = write_image(tmp_path / "b.png", np.zeros((12, 20), np.uint8))
    with pytest.raises(ImageSetError, match="differs in size"):
        single_pair(a, b)
    with pytest.raises(ImageSetError, match="no such image"):
        single_pair(a, tmp_path / "missing.png")
    (tmp_path / "c.png").write_bytes(b"not an image")
    with pytest.raises(ImageSetError, match="not a readable image"):
        single_pair(a, tmp_path / "c.png")
