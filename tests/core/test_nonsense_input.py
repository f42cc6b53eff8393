"""Plausible numbers from nonsense are refused: pixels outside the images, non-positive or NaN pixel
sigmas, a matching block that smears a surface into one depth, a pair count below one, a PLY whose
faces point past its vertices. Each was accepted (exit 0, a number) before."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon import MeasurementError, PlyError, ReconstructionError, ValueRangeError, VideoError
from uw_stereo_addon.geometry.examples import example_rig
from uw_stereo_addon.imaging.video import extract_pairs
from uw_stereo_addon.io.ply import read_ply, write_ply
from uw_stereo_addon.io.tables import write_table
from uw_stereo_addon.measurement.measures import measure_polyline
from uw_stereo_addon.reconstruction.dense import reconstruct_pair
from uw_stereo_addon.reconstruction.triangulation import triangulate
from uw_stereo_addon.rectification.correction import rectify
from uw_stereo_addon.rectification.images import StereoMaps

RIG = example_rig("thin_close").scaled(0.25)


def bar_pixels():
    X = np.array([[-0.2, 0.0, 1.5], [0.3, 0.05, 1.6]])
    return RIG.left.project(X).pixels, RIG.right.project(RIG.right_from_left(X)).pixels


def test_pixels_outside_the_images_do_not_triangulate():
    left, right = bar_pixels()
    assert triangulate(RIG, left, right).valid.all()
    far = left.copy()
    far[1] = (1e6, -5e5)
    tri = triangulate(RIG, far, right)
    assert tri.valid.tolist() == [True, False] and np.isnan(tri.points[1]).all()


def test_a_length_with_an_end_outside_the_image_is_refused():
    left, right = bar_pixels()
    assert 0.5 < measure_polyline(RIG, left, right).length_m < 0.6
    left[1, 0] = -10000.0
    with pytest.raises(MeasurementError, match=r"point\(s\) 2 lie outside the left image \(400x300 px\)"):
        measure_polyline(RIG, left, right)


@pytest.mark.parametrize("sigma", [-1.0, 0.0, float("nan"), float("inf")])
def test_pixel_sigmas_must_be_positive(sigma):
    left, right = bar_pixels()
    with pytest.raises(ValueRangeError, match="pixel_sigma: expected positive pixels"):
        triangulate(RIG, left, right, pixel_sigma=sigma)
    with pytest.raises(ValueRangeError):
        measure_polyline(RIG, left, right, pixel_sigma=[0.3, sigma])


def test_cli_refuses_a_negative_pixel_sigma(tmp_path):
    left, right = bar_pixels()
    rig_file = RIG.save_json(tmp_path / "rig.json")
    write_table(tmp_path / "pairs.csv", {"xl": left[:, 0], "yl": left[:, 1], "xr": right[:, 0], "yr": right[:, 1]})
    out = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "triangulate", "--rig", str(rig_file), "--pairs",
                          str(tmp_path / "pairs.csv"), "--out", str(tmp_path / "xyz.csv"), "--pixel-sigma", "-1"],
                         cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 2 and "pixel_sigma: expected positive pixels" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "xyz.csv").exists()


def test_a_block_that_spans_whole_objects_is_refused():
    rectification = rectify(RIG, (0.5, 3.0))
    image = np.zeros(RIG.left.image_size[::-1], np.uint8)
    with pytest.raises(ReconstructionError, match="the block must be at most 31 px"):
        reconstruct_pair(rectification, StereoMaps(rectification), image, image, block_px=1001)
    with pytest.raises(ReconstructionError, match="the step at most"):
        reconstruct_pair(rectification, StereoMaps(rectification), image, image, step_px=5000)


def test_a_pair_count_below_one_is_refused(tmp_path):
    with pytest.raises(VideoError, match="max_pairs: expected 1 or more"):
        extract_pairs(tmp_path / "l.mp4", tmp_path / "r.mp4", tmp_path / "out", max_pairs=-1)


def test_faces_past_the_vertices_are_refused(tmp_path):
    points, grey = np.zeros((3, 3)), np.zeros(3, np.uint8)
    good = write_ply(tmp_path / "good.ply", points, grey, np.array([[0, 1, 2]]))
    assert read_ply(good)[1].tolist() == [[0, 1, 2]]
    bad = write_ply(tmp_path / "bad.ply", points, grey, np.array([[0, 1, 7]]))
    with pytest.raises(PlyError, match="not a triangle of the file's 3 vertices"):
        read_ply(bad)
