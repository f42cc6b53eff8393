"""The precision planner (planning/): its predictions against what the product then measures.

- the pixel share of a point's and a length's sigma against the spread of triangulations of
  noisy pixels (Monte Carlo through the exact model), and against triangulate's own covariance;
- the calibration share against reconstruction.uncertainty.calibration_sigma, the propagation the
  measurements report;
- the grid's interpolated length fields against the exact length_sigma at the same ends;
- a planned rig equal to a calibrated one predicts the same as that rig without its covariance;
- the pinhole-absorbed error is small near the simulated boards and grows away from them;
- designs: bad files are named errors; the CLI writes its files and never overwrites silently.

The renders' check (predicted vs measured bar errors) is benchmarks/plan_accuracy.py.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon import StereoRig
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.planning.design import DesignError, RigDesign
from uw_stereo_addon.planning.pinhole import pinhole_absorbed_rig
from uw_stereo_addon.planning.precision import Grid, length_sigma, point_fields, predict_volume
from uw_stereo_addon.reconstruction.triangulation import triangulate
from uw_stereo_addon.reconstruction.uncertainty import calibration_sigma

RIG = example_rig("thick_far")
DESIGN = {"kind": "uw-stereo rig design", "schema_version": 1, "name": "test 300 mm", "image_size_px": [1000, 750],
          "pixel_pitch_um": 3.0, "focal_length_mm": 2.4, "baseline_mm": 300, "toe_in_deg": 3,
          "port": {"type": "flat", "interface_distance_mm": 30, "glass_thickness_mm": 10, "n_glass": 1.5},
          "water": {"n_water": 1.34}}
#: a plausible calibration covariance (diagonal): 1 mm of port distance, 1e-3 tilt tangents, 1 px
#: focal lengths and principal points, 0.3 mm and 0.5 mrad of extrinsics
SIGMAS = {"left.tilt_a": 1e-3, "left.tilt_b": 1e-3, "left.interface_distance_m": 1e-3, "right.tilt_a": 1e-3,
          "right.tilt_b": 1e-3, "right.interface_distance_m": 1e-3, "rig.rx": 5e-4, "rig.ry": 5e-4, "rig.rz": 5e-4,
          "rig.tx_m": 3e-4, "rig.ty_m": 3e-4, "rig.tz_m": 3e-4, "left.fx": 1.0, "left.cx": 1.0, "right.fx": 1.0,
          "right.cy": 1.0}


def with_covariance(rig: StereoRig) -> StereoRig:
    names = list(SIGMAS)
    meta = dict(rig.metadata, parameter_covariance={"names": names,
                                                    "matrix": np.diag([SIGMAS[n] ** 2 for n in names]).tolist()})
    return StereoRig(left=rig.left, right=rig.right, R=rig.R, T=rig.T, metadata=meta)


POINTS = np.array([[0.1, 0.05, 1.2], [-0.4, 0.2, 2.5], [0.5, -0.3, 3.2]])


def noisy_points(rig, pixels, sigma, n, seed):
    """Triangulations (n, K, 3) of ``pixels`` (K, 4) with Gaussian noise ``sigma`` px added."""
    q = pixels[None] + np.random.default_rng(seed).normal(0.0, sigma, (n, *pixels.shape))
    t = triangulate(rig, q[..., :2].reshape(-1, 2), q[..., 2:].reshape(-1, 2), iterations=3)
    return t.points.reshape(n, len(pixels), 3)


def test_point_sigma_matches_triangulate_and_the_spread_of_noisy_triangulations():
    pf = point_fields(RIG, POINTS, pixel_sigma=0.3)
    assert pf.overlap.all()
    tri = triangulate(RIG, pf.pixels[:, :2], pf.pixels[:, 2:], pixel_sigma=0.3)
    np.testing.assert_allclose(tri.points, POINTS, atol=1e-9)
    np.testing.assert_allclose(pf.covariance_pixels, tri.covariance, rtol=1e-4)
    spread = noisy_points(RIG, pf.pixels, 0.3, 3000, seed=1).std(axis=0)
    ratio = spread / np.sqrt(np.diagonal(pf.covariance_pixels, axis1=1, axis2=2))
    assert np.all(np.abs(ratio - 1) < 0.06), ratio  # 3000 draws: 1.3 % standard error


def test_length_sigma_matches_the_spread_of_noisy_lengths():
    a = POINTS[:2] - [[0.2, 0.0, 0.0], [0.0, 0.0, 0.0]]
    b = a + [[0.4, 0.0, 0.0], [0.2, 0.1, 0.4]]
    pixels, cal = length_sigma(RIG, a, b, pixel_sigma=0.2)
    assert np.all(np.isfinite(pixels))
    assert cal is None
    pf = point_fields(RIG, np.concatenate([a, b]), pixel_sigma=1.0)
    X = noisy_points(RIG, pf.pixels, 0.2, 3000, seed=2)
    spread = np.linalg.norm(X[:, 2:] - X[:, :2], axis=2).std(axis=0)
    assert np.all(np.abs(spread / pixels - 1) < 0.06), spread / pixels


def test_calibration_share_is_the_measurements_propagation():
    rig = with_covariance(RIG)
    a, b = POINTS, POINTS + [[0.25, 0.0, 0.0], [0.0, 0.3, 0.0], [0.2, 0.2, 0.3]]
    _, cal = length_sigma(rig, a, b, pixel_sigma=0.3)
    assert np.all(np.isfinite(cal))
    qa = point_fields(rig, a, pixel_sigma=1.0).pixels
    qb = point_fields(rig, b, pixel_sigma=1.0).pixels

    def lengths(r):
        return np.linalg.norm(triangulate(r, qb[:, :2], qb[:, 2:]).points - triangulate(r, qa[:, :2], qa[:, 2:]).points,
                              axis=1)

    np.testing.assert_allclose(cal, calibration_sigma(rig, lengths), rtol=1e-3)
    H = point_fields(rig, a, pixel_sigma=1.0).calibration_factor
    point_cal = np.sqrt(np.diagonal(H @ np.swapaxes(H, 1, 2), axis1=1, axis2=2))
    np.testing.assert_allclose(point_cal, calibration_sigma(rig, lambda r: triangulate(r, qa[:, :2], qa[:, 2:]).points),
                               rtol=1e-3)


def test_grid_length_fields_match_the_exact_ends():
    rig = with_covariance(RIG)
    grid = Grid(x_m=(-0.6, 0.8), y_m=(-0.5, 0.5), z_m=(1.5, 3.0), shape=(29, 21, 31))  # 5 cm steps
    pred = predict_volume(rig, grid, pixel_sigma=0.3, length_m=0.5)
    x, y, z = grid.axes()
    i, j, k = 14, 10, 15  # x 0.1, y 0.0, z 2.25
    centre = np.array([x[i], y[j], z[k]])
    assert pred.fields["length_orientations"][i, j, k] == len(pred.directions)
    a, b = centre - 0.25 * pred.directions, centre + 0.25 * pred.directions
    pixels, cal = length_sigma(rig, a, b, pixel_sigma=0.3)
    for name, exact in (("pixels", pixels), ("calibration", cal), ("total", np.hypot(pixels, cal))):
        assert pred.fields[f"length_worst_{name}_mm"][i, j, k] == pytest.approx(exact.max() * 1e3, rel=0.02)
        assert pred.fields[f"length_mean_{name}_mm"][i, j, k] == pytest.approx(exact.mean() * 1e3, rel=0.02)
    # and the point fields are exact at the grid points
    pf = point_fields(rig, centre[None], pixel_sigma=0.3)
    u = (centre - pred.centre_m) / np.linalg.norm(centre - pred.centre_m)
    depth = np.sqrt(u @ pf.covariance_pixels[0] @ u) * 1e3
    assert pred.fields["depth_pixels_mm"][i, j, k] == pytest.approx(depth, rel=1e-9)
    # outside the overlap there is nothing, and the totals are never below a share
    assert np.all(np.isnan(pred.fields["depth_pixels_mm"][~pred.overlap]))
    tot, pix = pred.fields["length_worst_total_mm"], pred.fields["length_worst_pixels_mm"]
    assert np.all(tot[np.isfinite(tot)] >= pix[np.isfinite(tot)])


def test_a_planned_rig_equal_to_a_calibrated_one_predicts_the_same(tmp_path):
    design = RigDesign.from_dict(DESIGN)
    calibrated = with_covariance(design.rig())
    calibrated.save_json(tmp_path / "rig.json")
    loaded = StereoRig.load_json(tmp_path / "rig.json")
    grid = Grid(x_m=(-1.0, 1.2), y_m=(-0.8, 0.8), z_m=(0.6, 3.0), shape=(12, 10, 14))
    planned = predict_volume(design.rig(), grid, pixel_sigma=0.25, length_m=0.3)
    without = predict_volume(loaded, grid, pixel_sigma=0.25, length_m=0.3, calibration=False)
    with_cal = predict_volume(loaded, grid, pixel_sigma=0.25, length_m=0.3)
    assert planned.overlap.sum() > 200
    np.testing.assert_array_equal(planned.overlap, without.overlap)
    assert set(planned.fields) == set(without.fields)
    for name, values in planned.fields.items():
        np.testing.assert_allclose(without.fields[name], values, rtol=1e-9, equal_nan=True, err_msg=name)
        np.testing.assert_allclose(with_cal.fields[name], values, rtol=1e-9, equal_nan=True, err_msg=name)
    assert "length_worst_calibration_mm" in with_cal.fields and "length_worst_calibration_mm" not in planned.fields


def test_pinhole_absorbed_error_grows_away_from_the_boards_and_with_the_port_distance():
    """A pinhole fitted at 1-2 m absorbs a thick port 80 mm from the lens only there (measured:
    -0.1 % at 1.5 m, -0.4 % at 3.9 m for 300 mm), a thin port 10 mm from the lens almost everywhere
    (under 0.01 %): refraction at a flat port is near single-viewpoint only when the port is close."""
    grid = Grid(x_m=(-0.3, 0.5), y_m=(-0.3, 0.3), z_m=(1.0, 4.0), shape=(9, 7, 31))
    z = grid.axes()[2]
    err = {}
    for housing in ("thick_far", "thin_close"):
        rig = example_rig(housing)
        pred = predict_volume(rig, grid, pixel_sigma=0.3, length_m=0.3,
                              pinhole_rig=pinhole_absorbed_rig(rig, depth_range_m=(1.0, 2.0), views=12))
        e = np.abs(pred.fields["pinhole_error_mean_pct"])
        err[housing] = np.nanmedian(e[:, :, (z > 1.3) & (z < 1.7)]), np.nanmedian(e[:, :, z > 3.5])
    near, far = err["thick_far"]
    assert near < 0.15 and far > 2.5 * near, err
    assert max(err["thin_close"]) < 0.2 * near, err
    assert pinhole_absorbed_rig(example_rig("air")) is None


@pytest.mark.parametrize("change, words", [
    ({"kind": "uw_stereo.rig"}, "kind is 'uw_stereo.rig'"),
    ({"schema_version": 2}, "schema_version 2"),
    ({"focal_length_mm": -3}, "focal_length_mm: expected a positive number"),
    ({"baseline_mm": "wide"}, "baseline_mm: expected a finite number"),
    ({"image_size_px": [1000]}, "image_size_px"),
    ({"port": {"type": "dome"}}, "dome ports are not in the planner yet"),
    ({"port": {"type": "flat", "n_glass": 0.9}}, "n_glass"),
    ({"toe_in_deg": 60}, "toe_in_deg"),
])
def test_bad_designs_are_named_errors(change, words):
    data = dict(DESIGN, **change)
    with pytest.raises(Exception) as e:
        RigDesign.from_dict(data, "d.json").rig()
    assert e.type.__module__.startswith("uw_stereo_addon") and words in str(e.value), str(e.value)


def test_a_design_missing_a_field_names_it_and_its_file(tmp_path):
    data = dict(DESIGN)
    data.pop("pixel_pitch_um")
    (tmp_path / "d.json").write_text(json.dumps(data))
    with pytest.raises(DesignError, match=r"d.json: pixel_pitch_um is missing"):
        RigDesign.load_json(tmp_path / "d.json")
    (tmp_path / "e.json").write_text("{not json")
    with pytest.raises(DesignError, match="not a design file: not valid JSON"):
        RigDesign.load_json(tmp_path / "e.json")


def test_bad_grids_are_named_errors():
    for kwargs, words in (({"x_m": (1.0, -1.0)}, "grid x"), ({"z_m": (-2.0, -1.0)}, "behind the cameras"),
                          ({"shape": (1, 5, 5)}, "grid shape"), ({"shape": (200, 200, 200)}, "coarser grid")):
        with pytest.raises(Exception, match=words):
            Grid(**{"x_m": (-1, 1), "y_m": (-1, 1), "z_m": (0.5, 3), "shape": (5, 5, 5), **kwargs})


def test_plan_cli_writes_compares_and_never_overwrites(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps(DESIGN))
    (tmp_path / "b.json").write_text(json.dumps(dict(DESIGN, baseline_mm=200, name="200 mm")))
    args = [sys.executable, "-m", "uw_stereo_addon", "plan", "--design", tmp_path / "a.json", "--design",
            tmp_path / "b.json", "--points", "12", "10", "14", "--z", "0.6", "3", "--out", tmp_path / "out"]
    run = subprocess.run(list(map(str, args)), check=False, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    for name in ("a/prediction.json", "a/grid.csv", "a/slices.png", "a/range.png", "b/prediction.json",
                 "comparison.md", "comparison.json", "comparison.png"):
        assert (tmp_path / "out" / name).is_file(), name
    rows = json.loads((tmp_path / "out" / "comparison.json").read_text())
    at_2m = {r["rig"]: r for r in rows if abs(r["z_m"] - 2.0) < 0.1}
    assert at_2m["b"]["depth_sigma_mm"] > 1.3 * at_2m["a"]["depth_sigma_mm"]  # shorter baseline: worse depth
    again = subprocess.run(list(map(str, args)), check=False, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "already exists" in again.stderr
    bad = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "plan", "--out", str(tmp_path / "o2")],
                         check=False, cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "at least one --rig" in bad.stderr


@pytest.mark.parametrize("bad, words", [(["--pixel-sigma", "-1"], "pixel_sigma"), (["--pixel-sigma", "nan"], "pixel_sigma"),
                                        (["--length-mm", "0"], "length"), (["--orientations", "0"], "orientations"),
                                        (["--z", "3", "1"], "grid z"), (["--points", "1", "5", "5"], "grid shape")])
def test_plan_refuses_bad_settings_before_making_anything(tmp_path, capsys, bad, words):
    from uw_stereo_addon.cli import main

    (tmp_path / "a.json").write_text(json.dumps(DESIGN))
    assert main(["plan", "--design", str(tmp_path / "a.json"), *bad, "--out", str(tmp_path / "out")]) == 2
    assert words in capsys.readouterr().err and not (tmp_path / "out").exists()
