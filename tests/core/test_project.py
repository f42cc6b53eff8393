"""Project folders and the main job's inputs: project.json, clicks.csv, their errors; the main job
on the sample project through the CLI (its whole run is tested with the .blend in tests/blender)."""

import csv
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.errors import UWStereoError
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import load_grey
from uw_stereo_addon.project.clicks import Clicked, read_clicks, refine_clicks
from uw_stereo_addon.project.config import ProjectError, load_project
from uw_stereo_addon.project.results import Result, results_table

SAMPLE = REPO / "sample_projects" / "flat_port_pair"


def write_project(folder, **changes):
    d = json.loads((SAMPLE / "project.json").read_text())
    d.update(changes)
    for k, v in list(d.items()):
        if v is None:
            del d[k]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "project.json").write_text(json.dumps(d))
    return folder


def test_sample_project_loads():
    p = load_project(SAMPLE)
    assert p.name == "flat_port_pair" and p.air.is_dir() and p.water.is_dir()
    assert set(p.scenes) == {"bar", "specimens"} and all(f.is_dir() for f in p.scenes.values())
    assert p.facts[1].glass_thickness_m == pytest.approx(0.025) and p.facts[0].n_glass == pytest.approx(1.492)
    assert p.pixel_sigma_px["corner"] == 0.03 and p.range_m == (0.5, 3.0)
    clicked = read_clicks(p.clicks, p.scenes)
    kinds = {m.kind for m in clicked}
    assert kinds == {"length", "height"}
    assert all(len(m.left) == 2 for m in clicked if m.kind == "length")
    assert all(len(m.left) >= 4 for m in clicked if m.kind == "height")


@pytest.mark.parametrize("changes, message", [
    ({"target": None}, "no 'target'"),
    ({"housings": {"left": {"n_glass": 1.5}}}, "no 'glass_thickness_mm'"),
    ({"working_range_m": [3.0, 1.0]}, "0 < near < far"),
    ({"working_range_m": [1, 2, 3]}, "expected \\[near m, far m\\]"),
    ({"water": [1.34]}, "must be an object"),
    ({"housings": {"left": {"glass_thickness_mm": "thick", "n_glass": 1.5}, "right": {}}}, "expected a finite number"),
    ({"sets": ["air", "water"]}, "must be an object"),
    ({"sets": {"air": "air", "water": "water", "scenes": "bar"}}, "must be a list of folder names"),
    ({"pixel_sigma_px": {"none": "x"}}, "expected a finite number"),
    ({"pixel_sigma_px": {"clicked": 0.2}}, "modes none, corner, match"),
    ({"pixel_sigma_px": -1}, "positive pixels"),
    ({"schema_version": 999}, "schema_version 999; this uw-stereo reads version 1"),
    ({"kind": "uw_stereo.rig"}, "a 'uw_stereo.rig' file, not a uw-stereo project"),
])
def test_project_errors_say_what_is_wrong(tmp_path, changes, message):
    with pytest.raises(ProjectError, match=message):
        load_project(write_project(tmp_path / "p", **changes))


def test_not_a_project(tmp_path):
    with pytest.raises(ProjectError, match="no project.json"):
        load_project(tmp_path)
    (tmp_path / "project.json").write_text("{ half written")
    with pytest.raises(ProjectError, match="not a project file: not valid JSON"):
        load_project(tmp_path)


@pytest.mark.parametrize("row, message", [
    ("dive,0000.png,fish,length,a,none,1,2,3,4", "set 'dive' is not one of the project's scene sets"),
    ("bar,0000.png,fish,area,a,none,1,2,3,4", "kind must be length or height"),
    ("bar,0000.png,fish,length,a,snap,1,2,3,4", "kind must be length or height and refine one of none, corner, match, plane, top"),
    ("bar,0000.png,fish,length,a,none,1,two,3,4", "the pixel columns must be numbers"),
    ("bar,0000.png,fish,length,a,corner,nan,2,3,4", "the pixel columns must be finite numbers"),
])
def test_click_errors_name_the_line(tmp_path, row, message):
    header = "set,pair,measurement,kind,point,refine,x_left,y_left,x_right,y_right"
    path = tmp_path / "clicks.csv"
    path.write_text(f"{header}\n{row}\n")
    with pytest.raises(ProjectError, match=f"line 2: {message}"):
        read_clicks(path, {"bar": SAMPLE / "bar"})
    path.write_text("set,pair\nbar,0000.png\n")
    with pytest.raises(ProjectError, match="no column measurement"):
        read_clicks(path, {"bar": SAMPLE / "bar"})


def test_refinement_moves_clicks_onto_the_truth():
    """Bar ends refined onto their checker corners in both images, plate points matched along the
    exact epipolar curve: each lands within a fraction of a pixel of its exact projection."""
    p = load_project(SAMPLE)
    truth = json.loads((SAMPLE / "truth.json").read_text())
    rig = StereoRig.from_dict(truth["rig"])
    gt = json.loads((SAMPLE / "bar" / "ground_truth.json").read_text())
    bar = next(m for m in read_clicks(p.clicks, p.scenes) if m.set == "bar")
    image = next(i for i in gt["images"] if i["name"] == bar.pair)
    left, right, warnings = refine_clicks(rig, bar, load_grey(SAMPLE / "bar" / "left" / bar.pair),
                                          load_grey(SAMPLE / "bar" / "right" / bar.pair))
    before = np.abs(np.array(bar.left) - image["pixels_left"]).max()
    assert np.abs(left - image["pixels_left"]).max() < 0.1 < before
    assert np.abs(right - image["pixels_right"]).max() < 0.1 and not warnings


def test_saddle_refinement_on_a_synthetic_checker_corner_and_its_refusal():
    """A blurred 2x2 checker with its corner at a known sub-pixel place: found within 0.02 px from a
    click 1.5 px off; a plain bright spot has no saddle and is refused."""
    import cv2

    from uw_stereo_addon.measurement.clicks import refine_saddle
    from uw_stereo_addon.measurement.measures import MeasurementError

    corner = np.array([40.40625, 31.78125])  # halfway between two samples of the 16x supersampled grid
    # supersampled checker: dark where (x - cx) and (y - cy) have the same sign
    s = 16
    ys, xs = np.mgrid[0:64 * s, 0:80 * s] / s
    checker = np.where((xs - corner[0]) * (ys - corner[1]) > 0, 40.0, 210.0)
    image = cv2.resize(cv2.GaussianBlur(checker, (0, 0), 1.2 * s), (80, 64), interpolation=cv2.INTER_AREA)
    image = image + (np.random.default_rng(3).normal(0, 1.0, image.shape))
    truth = corner - 0.5 + 0.5 / s  # pixel centres at integers (OpenCV), block averages of s x s samples
    found = refine_saddle(image.astype(np.float32), truth + [1.5, -1.0])
    assert np.linalg.norm(found - truth) < 0.02, found - truth
    spot = cv2.GaussianBlur(np.pad(np.ones((1, 1)) * 255.0, 30), (0, 0), 3.0).astype(np.float32)
    with pytest.raises(MeasurementError, match="no checker corner"):
        refine_saddle(spot, np.array([30.0, 30.0]))


def test_table_marks_unknown_truth():
    m = Clicked("bar", "0000.png", "fish 1", "length", ["a", "b"], ["none", "none"], [[0, 0], [1, 1]], [[0, 0], [1, 1]])
    r = Result(m, np.zeros((2, 2)), np.zeros((2, 2)), 312.4, 1.2, 1.0, 0.5, 1.8, 0.2, 0.1,
               np.array([[0.0, 0.0, 1.8], [0.3, 0.0, 1.8]]), [])
    table = results_table([r])
    assert "| fish 1 | 1.80 | 312.40 | 1.20 | - | - | - | - | pass |" in table
    assert "lengths:" not in table  # no summary without truth


def test_run_refuses_to_replace_an_earlier_run(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "rig.json").write_text("{}")
    cmd = [sys.executable, "-m", "uw_stereo_addon", "run", str(SAMPLE), "--out", str(out)]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 2 and "already exists with earlier outputs" not in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(cmd + ["--overwrite"], cwd=REPO, capture_output=True, text=True)  # not a finished output:
    assert r.returncode == 2 and "nothing in it is replaced" in r.stderr  # even --overwrite leaves it alone
    assert (out / "rig.json").read_text() == "{}"
    (out / ".uw-stereo-output.json").write_text("{}")  # an earlier run's folder
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 2 and "already exists with earlier outputs" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing beside it


def test_run_reports_a_missing_set(tmp_path):
    project = tmp_path / "p"
    shutil.copytree(SAMPLE, project, ignore=shutil.ignore_patterns("air"))
    r = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "run", str(project), "--out", str(tmp_path / "o")],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 2 and "air" in r.stderr and "Traceback" not in r.stderr


def test_cli_measures_a_clicks_file(tmp_path):
    """`measure --clicks` refines and measures the sample's clicks with any rig (here the true one)."""
    rig = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])
    rig_file = rig.save_json(tmp_path / "rig.json")
    bar = tmp_path / "bar.csv"
    lines = (SAMPLE / "clicks.csv").read_text().splitlines()
    bar.write_text("\n".join([lines[0]] + [ln for ln in lines[1:] if ln.startswith("bar,")]) + "\n")
    cmd = [sys.executable, "-m", "uw_stereo_addon", "measure", "--rig", str(rig_file), "--clicks", str(bar),
           "--sets", f"bar={SAMPLE / 'bar'}", "--out", str(tmp_path / "m.csv")]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "m.csv") as f:
        values = [float(row["value_mm"]) for row in csv.DictReader(f)]
    assert len(values) == 6 and max(abs(v - 500.0) for v in values) < 1.2
    r = subprocess.run(cmd[:-2] + ["--points", str(bar), "--out", str(tmp_path / "n.csv")], cwd=REPO,
                       capture_output=True, text=True)
    assert r.returncode == 2 and "give one of --points" in r.stderr


@pytest.mark.parametrize("surfaces, message", [
    ({"dive": [0.5, 1.0]}, "'dive' is not one of the scene sets"),
    ({"specimens": [1.0, 0.5]}, "need 0 < near < far"),
    ({"specimens": "near"}, "expected \\[near m, far m\\]"),
])
def test_surface_settings_are_checked(tmp_path, surfaces, message):
    with pytest.raises(ProjectError, match=message):
        load_project(write_project(tmp_path / "p", surfaces=surfaces))


def test_clicks_are_checked_before_any_work(tmp_path):
    """A pair that is not in its set, a length of one point, a click outside the image: named errors
    (the first two before calibrating)."""
    from uw_stereo_addon.project.clicks import check_clicked
    from uw_stereo_addon.project.results import measure_clicks

    header = "set,pair,measurement,kind,point,refine,x_left,y_left,x_right,y_right"
    path = tmp_path / "clicks.csv"
    path.write_text(f"{header}\nbar,9999.png,fish,length,a,none,1,2,3,4\nbar,9999.png,fish,length,b,none,5,6,7,8\n")
    with pytest.raises(ProjectError, match="fish: set bar has no pair 9999.png"):
        check_clicked(read_clicks(path, {"bar": SAMPLE / "bar"}), {"bar": SAMPLE / "bar"})
    path.write_text(f"{header}\nbar,0000.png,fish,length,a,none,1,2,3,4\n")
    with pytest.raises(ProjectError, match="a length needs at least 2 points, got 1"):
        check_clicked(read_clicks(path, {"bar": SAMPLE / "bar"}), {"bar": SAMPLE / "bar"})
    path.write_text(f"{header}\nbar,0000.png,fish,length,a,corner,-40,2,3,4\nbar,0000.png,fish,length,b,none,5,6,7,8\n")
    rig = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])
    with pytest.raises(UWStereoError, match=r"fish \(bar/0000.png\): left click 1 at \(-40.0, 2.0\) px is outside"):
        measure_clicks(rig, read_clicks(path, {"bar": SAMPLE / "bar"}), {"bar": SAMPLE / "bar"},
                       pixel_sigma={"none": 0.3, "corner": 0.03, "match": 0.15})


@pytest.mark.parametrize("refines, message", [
    (("top", "none"), "fish, a: refine 'top' is for a height's top"),
    (("none", "plane"), "fish, b: refine 'plane' is for a height's base points"),
])
def test_photometric_refinement_of_a_length_is_refused(tmp_path, refines, message):
    from uw_stereo_addon.project.clicks import check_clicked

    path = tmp_path / "clicks.csv"
    path.write_text("set,pair,measurement,kind,point,refine,x_left,y_left,x_right,y_right\n"
                    f"bar,0000.png,fish,length,a,{refines[0]},1,2,3,4\nbar,0000.png,fish,length,b,{refines[1]},5,6,7,8\n")
    with pytest.raises(ProjectError, match=message):
        check_clicked(read_clicks(path, {"bar": SAMPLE / "bar"}), {"bar": SAMPLE / "bar"})


def test_a_height_fitted_to_the_images_needs_its_points_in_place(tmp_path):
    """'top' only on a height's first point, 'plane' on 3 or more of its base points."""
    from uw_stereo_addon.project.clicks import check_clicked

    def clicks(refines):
        path = tmp_path / "clicks.csv"
        path.write_text("set,pair,measurement,kind,point,refine,x_left,y_left,x_right,y_right\n" + "".join(
            f"specimens,0000.png,dome,height,p{k},{how},{10 + k},20,5,20\n" for k, how in enumerate(refines)))
        return read_clicks(path, {"specimens": SAMPLE / "specimens"})

    sets = {"specimens": SAMPLE / "specimens"}
    with pytest.raises(ProjectError, match="dome, p1: refine 'top' is for a height's top"):
        check_clicked(clicks(["none", "top", "none", "none"]), sets)
    with pytest.raises(ProjectError, match="dome, p0: refine 'plane' is for a height's base points"):
        check_clicked(clicks(["plane", "plane", "plane", "plane"]), sets)
    with pytest.raises(ProjectError, match="fitted around 3 or more 'plane' points, 2 given"):
        check_clicked(clicks(["top", "plane", "plane", "match"]), sets)
    check_clicked(clicks(["top", "plane", "plane", "plane"]), sets)


def test_refine_modes_plane_and_top_fit_the_sample_heights():
    """The sample's first specimen pair, clicked at 0.3 px: every height within 0.5 mm once its top
    and base plane are fitted to the images (with the renders' rig)."""
    from uw_stereo_addon.project.config import DEFAULT_PIXEL_SIGMA_PX
    from uw_stereo_addon.project.results import measure_clicks

    p = load_project(SAMPLE)
    truth = json.loads((SAMPLE / "truth.json").read_text())
    rig = StereoRig.from_dict(truth["rig"])
    heights = [m for m in read_clicks(p.clicks, p.scenes) if m.kind == "height" and m.pair == "0000.png"]
    assert heights and all(m.refine == ["top"] + ["plane"] * (len(m.refine) - 1) for m in heights)
    results = measure_clicks(rig, heights, p.scenes, pixel_sigma=DEFAULT_PIXEL_SIGMA_PX,
                             truth=truth["measurements"])
    errors = np.array([r.error_mm for r in results])
    assert np.all(np.abs(errors) < 0.5), errors


def test_truth_and_output_folder_errors(tmp_path):
    from uw_stereo_addon.io.files import check_output_folder
    from uw_stereo_addon.project.config import read_truth

    (tmp_path / "truth.json").write_text('{"measurements": {"bar": {"kind": "length"}}}')
    with pytest.raises(ProjectError, match="cannot read it"):
        read_truth(tmp_path / "truth.json")
    (tmp_path / "file").write_text("x")
    with pytest.raises(UWStereoError, match="is a file, not a folder"):
        check_output_folder(tmp_path / "file", overwrite=True)
