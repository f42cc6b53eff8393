"""Refined triangulation with covariance, lengths with sigma (pixel + calibration), epipolar curves,
planes and heights, and the triangulate / measure commands."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.io.tables import TableError, read_columns, write_table
from uw_stereo_addon.measurement.clicks import curve_distance_px, epipolar_curve, refine_along_curve
from uw_stereo_addon.measurement.measures import MeasurementError, fit_plane, heights_above, measure_polyline
from uw_stereo_addon.reconstruction.triangulation import triangulate
from uw_stereo_addon.reconstruction.uncertainty import calibration_covariance, calibration_sigma, perturbed


def project_pair(rig, X):
    return rig.left.project(X).pixels, rig.right.project(rig.right_from_left(X)).pixels


@pytest.mark.parametrize("housing", ["thin_close", "thick_far", "tilted"])
def test_triangulation_is_exact_and_its_covariance_honest(housing, rng):
    rig = example_rig(housing)
    X = rng.uniform([-0.4, -0.3, 0.8], [0.4, 0.3, 4.0], (4000, 3))
    pl, pr = project_pair(rig, X)
    seen = rig.left.pinhole.in_image(pl) & rig.right.pinhole.in_image(pr)  # what images can hold
    X, pl, pr = X[seen], pl[seen], pr[seen]
    exact = triangulate(rig, pl, pr)
    np.testing.assert_allclose(exact.points, X, atol=1e-9)
    assert np.max(exact.reprojection_px) < 1e-6
    sigma = 0.2
    noisy = triangulate(rig, pl + rng.normal(0, sigma, pl.shape), pr + rng.normal(0, sigma, pr.shape), pixel_sigma=sigma)
    e = noisy.points - X
    chi2 = np.einsum("ni,nij,nj->n", e, np.linalg.inv(noisy.covariance), e)
    assert np.mean(chi2) / 3 == pytest.approx(1.0, abs=0.08)  # standardised errors have unit spread


def test_triangulation_flags_points_behind_the_cameras():
    rig = example_rig("thick_far")
    # rays that diverge (left pixel far left, right pixel far right), and rays that cross inside the
    # housings (right in front of the glass: not in the water)
    inside = project_pair(replace(rig, left=replace(rig.left, port=None), right=replace(rig.right, port=None)),
                          np.array([[0.1, 0.0, 0.05]]))
    tri = triangulate(rig, [[100.0, 600.0], [800.0, 600.0], inside[0][0]], [[1500.0, 600.0], [700.0, 600.0], inside[1][0]])
    assert tri.valid.tolist() == [False, True, False]
    assert np.all(np.isnan(tri.points[0]))


def test_length_sigma_matches_monte_carlo(rng):
    rig = example_rig("thick_far")
    X = np.array([[0.1, 0.05, 2.0], [0.6, 0.05, 2.1]])
    pl, pr = project_pair(rig, X)
    m = measure_polyline(rig, pl, pr, pixel_sigma=0.2)
    assert m.length_m == pytest.approx(np.linalg.norm(X[1] - X[0]), abs=1e-12)
    assert m.sigma_calibration_m is None and m.sigma_m == m.sigma_pixels_m
    lengths = [measure_polyline(rig, pl + rng.normal(0, 0.2, pl.shape), pr + rng.normal(0, 0.2, pr.shape)).length_m
               for _ in range(400)]
    assert np.std(lengths) == pytest.approx(m.sigma_m, rel=0.12)
    poly = measure_polyline(rig, *project_pair(rig, np.array([X[0], [0.3, 0.2, 2.05], X[1]])))
    assert poly.length_m > m.length_m


def test_calibration_covariance_propagates(rng):
    rig = example_rig("thick_far")
    names = ["left.interface_distance_m", "right.interface_distance_m", "left.fx", "right.cx", "rig.tx_m", "n_water", "left.tilt_a"]
    sig = np.array([1e-3, 1e-3, 0.5, 0.5, 2e-4, 2e-4, 1e-3])
    cov = {"names": names, "matrix": np.diag(sig**2).tolist()}
    rig_c = replace(rig, metadata={"parameter_covariance": cov})
    X = np.array([[0.1, 0.05, 2.0], [0.6, 0.05, 2.1]])
    pl, pr = project_pair(rig, X)
    m = measure_polyline(rig_c, pl, pr, pixel_sigma=0.2)
    assert m.sigma_calibration_m > 0 and m.sigma_m == pytest.approx(np.hypot(m.sigma_pixels_m, m.sigma_calibration_m))
    # a Monte Carlo over calibrations drawn from the covariance gives the same spread
    def length(r):
        return np.linalg.norm(np.diff(triangulate(r, pl, pr).points, axis=0))
    draws = []
    for _ in range(300):
        r = rig
        for name, s in zip(names, sig):
            r = perturbed(r, name, rng.normal(0, s))
        draws.append(length(r))
    assert np.std(draws) == pytest.approx(calibration_sigma(rig_c, length), rel=0.15)
    for name in names:  # each parameter really moves the rig
        assert not perturbed(rig, name, 1e-3).equals(rig)


def test_epipolar_curve_passes_through_the_match():
    rig = example_rig("thick_far")
    X = np.array([[0.2, -0.1, 1.7]])
    pl, pr = project_pair(rig, X)
    curve = epipolar_curve(rig, pl[0], (0.5, 8.0), samples=400)
    assert curve_distance_px(curve, pr[0]) < 0.01
    assert curve_distance_px(curve, pr[0] + [0.0, 5.0]) == pytest.approx(5.0, abs=0.1)
    assert np.ptp(curve[:, 1]) > 0.5  # a curve, not a row: the port bends it
    with pytest.raises(MeasurementError, match="no ray"):
        epipolar_curve(rig, [np.nan, 0.0])


def test_plane_fit_and_heights(rng):
    n = np.array([0.1, -0.2, -1.0])
    n /= np.linalg.norm(n)
    base = rng.uniform(-0.3, 0.3, (500, 3))
    base -= np.outer(base @ n - (-2.0), n)  # on n . X = -2
    noisy = base + rng.normal(0, 0.0005, (500, 1)) * n
    plane = fit_plane(noisy)
    assert abs(plane.normal @ n) == pytest.approx(1.0, abs=1e-4)
    assert plane.rms_m == pytest.approx(0.0005, rel=0.1) and plane.count == 500
    apex = base[0] + 0.025 * plane.normal
    assert heights_above(plane, apex) == pytest.approx(0.025, abs=2e-4)
    with pytest.raises(MeasurementError, match="3 or more"):
        fit_plane(noisy[:2])
    with pytest.raises(MeasurementError, match="on a line"):
        fit_plane(np.outer(np.arange(5.0), [1.0, 2.0, 3.0]))


def test_measure_needs_two_points_in_both_images():
    rig = example_rig("thin_close")
    with pytest.raises(MeasurementError, match="2 or more points"):
        measure_polyline(rig, [[1.0, 2.0]], [[1.0, 2.0]])
    with pytest.raises(MeasurementError, match="do not triangulate"):
        measure_polyline(rig, [[100.0, 600.0], [800.0, 600.0]], [[1500.0, 600.0], [700.0, 600.0]])


def test_tables(tmp_path):
    p = write_table(tmp_path / "t.csv", {"a": np.array([1.5, 2.0]), "b": np.array([3, 4])})
    assert read_columns(p, ("b", "a"))["a"].tolist() == [1.5, 2.0]
    with pytest.raises(TableError, match="no column c"):
        read_columns(p, ("a", "c"))
    (tmp_path / "bad.csv").write_text("a,b\n1,x\n")
    with pytest.raises(TableError, match="line 2, column b: not a number"):
        read_columns(tmp_path / "bad.csv", ("a", "b"))
    with pytest.raises(Exception, match="already exists"):
        write_table(p, {"a": np.array([1.0])})


def cli(*args):
    return subprocess.run([sys.executable, "-m", "uw_stereo_addon", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True)


def test_cli_triangulate_and_measure_agree_with_the_core(tmp_path, rng):
    rig = example_rig("thick_far")
    rig_file = rig.save_json(tmp_path / "rig.json")
    X = rng.uniform([-0.3, -0.2, 1.0], [0.3, 0.2, 3.0], (6, 3))
    pl, pr = project_pair(rig, X)
    write_table(tmp_path / "pairs.csv", {"xl": pl[:, 0], "yl": pl[:, 1], "xr": pr[:, 0], "yr": pr[:, 1]})
    out = cli("triangulate", "--rig", rig_file, "--pairs", tmp_path / "pairs.csv", "--out", tmp_path / "xyz.csv")
    assert out.returncode == 0, out.stderr
    got = read_columns(tmp_path / "xyz.csv", ("X_m", "Y_m", "Z_m", "valid"))
    np.testing.assert_allclose(np.column_stack([got["X_m"], got["Y_m"], got["Z_m"]]), X, atol=1e-8)
    cols = {}
    for i, k in ((1, 0), (2, 1)):
        cols.update({f"xl{i}": pl[k::2, 0], f"yl{i}": pl[k::2, 1], f"xr{i}": pr[k::2, 0], f"yr{i}": pr[k::2, 1]})
    write_table(tmp_path / "ends.csv", cols)
    out = cli("measure", "--rig", rig_file, "--points", tmp_path / "ends.csv", "--pixel-sigma", 0.1,
              "--out", tmp_path / "lengths.csv")
    assert out.returncode == 0, out.stderr
    lengths = read_columns(tmp_path / "lengths.csv", ("length_mm", "sigma_mm"))
    for row, (a, b) in enumerate(zip(X[0::2], X[1::2])):
        core = measure_polyline(rig, pl[2 * row:2 * row + 2], pr[2 * row:2 * row + 2], pixel_sigma=0.1)
        assert lengths["length_mm"][row] == pytest.approx(np.linalg.norm(a - b) * 1e3, abs=1e-5)
        assert lengths["sigma_mm"][row] == pytest.approx(core.sigma_m * 1e3, rel=1e-6)
    bad = cli("measure", "--rig", rig_file, "--points", tmp_path / "pairs.csv", "--out", tmp_path / "x.csv")
    assert bad.returncode == 2 and "no column xl1" in bad.stderr


def test_template_refinement_finds_the_match_on_the_curve(rng):
    """A textured plane imaged by both cameras through the ports (exact projections via remap):
    a right click 4 px off along the curve is brought back to within 0.3 px."""
    import cv2

    rig = example_rig("thick_far").scaled(0.5)
    w, h = rig.left.image_size
    texture = cv2.GaussianBlur((rng.random((600, 600)) * 255).astype(np.float32), (0, 0), 2.0)
    # the image of the plane z = 1.5 m, texel (u, v) at X = ((u - 300) / 400, (v - 300) / 400, 1.5) m
    def render(cam, to_cam):
        px = np.stack(np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float)), axis=-1).reshape(-1, 2)
        rays = cam.backproject(px)
        o, d = to_cam(rays.origins, rays.directions)
        s = (1.5 - o[:, 2]) / d[:, 2]
        X = o + s[:, None] * d
        mx = (X[:, 0] * 400 + 300).reshape(h, w).astype(np.float32)
        my = (X[:, 1] * 400 + 300).reshape(h, w).astype(np.float32)
        return cv2.remap(texture, mx, my, cv2.INTER_CUBIC)
    left = render(rig.left, lambda o, d: (o, d))
    right = render(rig.right, lambda o, d: (rig.left_from_right(o), d @ rig.R))
    X = np.array([[0.05, -0.03, 1.5]])
    pl, pr = project_pair(rig, X)
    curve = epipolar_curve(rig, pl[0], (0.5, 6.0), samples=400)
    direction = np.diff(curve[~np.isnan(curve[:, 0])], axis=0).mean(axis=0)
    guess = pr[0] + 4.0 * direction / np.linalg.norm(direction)
    found, score = refine_along_curve(left, right, pl[0], curve, guess)
    assert np.linalg.norm(found - pr[0]) < 0.3 and score > 0.9
    with pytest.raises(MeasurementError, match="more than 30 px"):
        refine_along_curve(left, right, pl[0], curve, pr[0] + [0.0, 200.0])


def test_cli_triangulate_adds_the_calibration_share(tmp_path):
    rig = replace(example_rig("thick_far"), metadata={"parameter_covariance": {
        "names": ["left.interface_distance_m", "left.fx"], "matrix": np.diag([4e-6, 1.0]).tolist()}})
    rig_file = rig.save_json(tmp_path / "rig.json")
    X = np.array([[0.1, 0.0, 1.5], [-0.2, 0.1, 2.5]])
    pl, pr = project_pair(rig, X)
    write_table(tmp_path / "pairs.csv", {"xl": pl[:, 0], "yl": pl[:, 1], "xr": pr[:, 0], "yr": pr[:, 1]})
    out = cli("triangulate", "--rig", rig_file, "--pairs", tmp_path / "pairs.csv", "--out", tmp_path / "xyz.csv")
    assert out.returncode == 0 and "pixel noise and calibration" in out.stdout
    with_cal = read_columns(tmp_path / "xyz.csv", ("sigma_Z_m",))["sigma_Z_m"]
    pixel_only = np.sqrt(triangulate(rig, pl, pr).covariance[:, 2, 2])
    cal = calibration_sigma(rig, lambda r: triangulate(r, pl, pr).points)[:, 2]
    assert np.all(cal > 0) and np.all(with_cal > pixel_only)
    np.testing.assert_allclose(with_cal, np.hypot(pixel_only, cal), rtol=1e-6)


def test_repeated_point_is_refused():
    rig = example_rig("thin_close")
    pl, pr = project_pair(rig, np.array([[0.1, 0.0, 1.5], [0.1, 0.0, 1.5], [0.3, 0.0, 1.5]]))
    with pytest.raises(MeasurementError, match="same point"):
        measure_polyline(rig, pl, pr)


def test_height_sigma_matches_monte_carlo(rng):
    from uw_stereo_addon.measurement.measures import measure_height

    rig = example_rig("thin_close")
    base = np.array([[0.0, 0.0, 1.0], [0.2, 0.0, 1.05], [0.0, 0.15, 1.0], [0.2, 0.15, 1.05]])
    n = np.cross(base[1] - base[0], base[2] - base[0])
    n /= np.linalg.norm(n)
    on_plane = base[0] + 1.5 * (base[1] - base[0]) + 1.3 * (base[2] - base[0])  # outside the base: tilt matters
    top = on_plane - 0.03 * n * np.sign(n[2])
    pl, pr = project_pair(rig, np.vstack([top, base]))
    m = measure_height(rig, pl, pr, pixel_sigma=0.2)
    assert m.height_m == pytest.approx(0.03, abs=1e-9) and m.sigma_calibration_m is None
    draws = [measure_height(rig, pl + rng.normal(0, 0.2, pl.shape), pr + rng.normal(0, 0.2, pr.shape)).height_m
             for _ in range(300)]
    assert np.std(draws) == pytest.approx(m.sigma_m, rel=0.15)


def test_curve_matching_interpolates_below_its_step():
    """A smooth texture shifted by a known sub-pixel amount along a straight 'curve': the parabola
    through the correlation peak finds the shift within 0.05 px (the 0.25 px samples alone: up to
    0.125 px off)."""
    import cv2

    rng = np.random.default_rng(5)
    left = cv2.GaussianBlur((rng.random((120, 200)) * 255).astype(np.float32), (0, 0), 2.5)
    errors = []
    for shift in (0.13, 0.37, 0.61, 0.88):
        M = np.float32([[1, 0, shift], [0, 1, 0]])  # right(x) = left(x - shift): the match moves by +shift
        right = cv2.warpAffine(left, M, (200, 120), flags=cv2.INTER_CUBIC)
        curve = np.column_stack([np.linspace(60.0, 140.0, 81), np.full(81, 60.0)])
        found, _ = refine_along_curve(left, right, (100.0, 60.0), curve, (101.0, 60.0))
        errors.append(abs(found[0] - (100.0 + shift)))
    assert max(errors) < 0.05, errors


def test_covariance_names_of_older_rig_files_are_read_as_today():
    """Rig files written before the port distance had one name ('left.d_m') keep their covariance."""
    old = {"names": ["left.d_m", "right.d_m"], "matrix": np.diag([4e-6, 1e-6]).tolist()}
    rig = replace(example_rig("thick_far"), metadata={"parameter_covariance": old})
    names, C = calibration_covariance(rig)
    assert names == ["left.interface_distance_m", "right.interface_distance_m"] and C[0, 0] == 4e-6
