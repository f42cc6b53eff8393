"""The pictures the product writes (matplotlib, Agg): each plotting function writes a PNG that opens,
is not blank, and is not written over unless asked (io.files semantics: OutputExistsError, the old
file untouched).

- io.figures: figure / save_figure;
- calibration.report: plot_coverage, plot_residuals (few views: a legend; many: a colour bar);
- rectification.images: residual_picture;
- planning.plots: plot_slices, plot_range;
- benchmarks/calibration_accuracy.py: plot, on its saved results.
"""

import json
import sys

import cv2
import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.calibration.report import plot_coverage, plot_residuals
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.io.figures import figure, save_figure
from uw_stereo_addon.io.files import OutputExistsError
from uw_stereo_addon.planning.plots import plot_range, plot_slices
from uw_stereo_addon.planning.precision import Grid, predict_volume
from uw_stereo_addon.rectification.images import epipolar_preview, preview_step_px, residual_picture

SIZE = (800, 600)  # image (width, height) px


def views(n, rng):
    """n views of 20 points (px) inside SIZE and their residuals (px)."""
    points = [rng.uniform((50, 40), (750, 560), (20, 2)) for _ in range(n)]
    return points, [rng.normal(0.0, 0.1, (20, 2)) for _ in range(n)]


def check_png(path):
    """The PNG opens, has a plausible size and is not one flat colour."""
    image = cv2.imread(str(path))
    assert image is not None, f"{path} does not open"
    assert image.shape[0] > 200 and image.shape[1] > 300
    assert image.std() > 5, f"{path} is blank"
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    assert (grey < 128).mean() > 0.002, f"{path} has no text or lines"  # axes, ticks and labels are dark


def check_refused(write, path):
    """A second write without overwrite is refused and leaves the file as it was; with overwrite it
    goes through."""
    before = path.read_bytes()
    with pytest.raises(OutputExistsError):
        write(overwrite=False)
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temporary file left
    write(overwrite=True)
    check_png(path)


def test_save_figure(tmp_path):
    fig = figure(4, 3)
    fig.add_subplot().plot([0, 1], [0, 1])
    path = save_figure(fig, tmp_path / "f.png")
    check_png(path)
    assert cv2.imread(str(path)).shape[:2] == (330, 440)  # 4 x 3 in at 110 dpi
    check_refused(lambda overwrite: save_figure(fig, path, overwrite=overwrite), path)


@pytest.mark.parametrize("n_views", [3, 14])
def test_calibration_pictures(tmp_path, rng, n_views):
    points, residuals = views(n_views, rng)
    residuals[0][0] = np.nan  # a point that did not triangulate
    names = [f"{k:04d}.png" for k in range(n_views)]
    for name, write in (
            ("coverage.png", lambda path, overwrite: plot_coverage(SIZE, points, path, names=names, title="left",
                                                                   overwrite=overwrite)),
            ("residuals.png", lambda path, overwrite: plot_residuals(SIZE, points, residuals, path, names=names,
                                                                     overwrite=overwrite))):
        folder = tmp_path / name.removesuffix(".png")
        folder.mkdir()
        path = write(folder / name, False)
        check_png(path)
        check_refused(lambda overwrite, path=path, write=write: write(path, overwrite), path)


def test_correction_residual_picture(tmp_path):
    gy, gx = np.mgrid[0:75, 0:100]
    maps = {"left": np.hypot(gx - 50, gy - 37) / 60.0, "right": np.hypot(gx - 45, gy - 37) / 50.0}
    maps["right"][:5, :5] = np.nan  # no ray there
    path = residual_picture(maps, SIZE, tmp_path / "residuals.png")
    check_png(path)
    check_refused(lambda overwrite: residual_picture(maps, SIZE, path, overwrite=overwrite), path)


def green_lines(path) -> int:
    """How many horizontal green lines (the epipolar lines) cross most of the figure."""
    image = cv2.imread(str(path)).astype(int)
    green = (image[..., 1] > 170) & (image[..., 2] < 90) & (image[..., 0] < 160)  # BGR
    rows = green.sum(axis=1) > 0.4 * image.shape[1]
    return int(np.count_nonzero(rows[1:] & ~rows[:-1]) + rows[0])  # runs of such rows


@pytest.mark.parametrize("shape, dtype, value", [((300, 400), np.uint8, 128), ((300, 400, 3), np.uint8, 90),
                                                 ((300, 400), np.uint16, 3000)])
def test_epipolar_preview(tmp_path, shape, dtype, value):
    """A figure (not the raw pair): both images with pixel axes and lines every N px across both."""
    left, right = np.full(shape, value, dtype), np.full(shape, value // 2, dtype)
    path = epipolar_preview(left, right, tmp_path / "preview.png")
    check_png(path)
    h, w = shape[:2]
    assert cv2.imread(str(path)).shape[:2] != (h, 2 * w)
    step = preview_step_px(h)
    assert step == 20 and green_lines(path) == len(range(step, h, step)) == 14
    check_refused(lambda overwrite: epipolar_preview(left, right, path, every_px=50, overwrite=overwrite), path)
    assert green_lines(path) == 5  # 50 ... 250 px


def test_preview_step_is_round_and_gives_at_most_24_lines():
    for h in (120, 300, 600, 1080, 1200, 3000, 4000):
        step = preview_step_px(h)
        assert h / step <= 24 and step in (10, 20, 25, 50, 100, 200, 250, 500, 1000), h


def test_planning_plots(tmp_path):
    rig = example_rig("thick_far")
    pred = predict_volume(rig, Grid(x_m=(-0.8, 1.0), y_m=(-0.6, 0.6), z_m=(0.8, 3.0), shape=(7, 5, 8)),
                          pixel_sigma=0.3, length_m=0.3, calibration=False)
    (tmp_path / "s").mkdir()
    (tmp_path / "r").mkdir()
    path = plot_slices(pred, tmp_path / "s" / "slices.png", title="test")
    check_png(path)
    check_refused(lambda overwrite: plot_slices(pred, path, overwrite=overwrite), path)
    path = plot_range({"a": pred, "b": pred}, tmp_path / "r" / "range.png")
    check_png(path)
    check_refused(lambda overwrite: plot_range({"a": pred}, path, overwrite=overwrite), path)


def test_benchmark_plot_on_saved_results(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import calibration_accuracy

    results = json.loads((REPO / "benchmarks" / "results" / "calibration_accuracy.json").read_text())
    path = calibration_accuracy.plot(results, tmp_path / "calibration_accuracy.png")
    check_png(path)
    sys.modules.pop("calibration_accuracy", None)
