"""The main job end to end, as the README runs it: scripts/uw_job.py on the sample project calibrates,
corrects, measures the clicked bar and specimens, writes the .blend and prints the table; the .blend
reopens with the rig, the measurements and the points, and measuring goes on in it."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, bpy, extension

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
names = extension("names")
set_name = extension("reconstruct_ops").set_name
SURFACE = names.surface("specimens", "0000.png")  # the first pair's surface


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    out = tmp_path_factory.mktemp("main_job") / "run"
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "uw_job.py"), str(SAMPLE), "--out", str(out)],
                       cwd=REPO, check=False, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out, r.stdout


def rows(out):
    with open(out / "measurements.csv") as f:
        return list(csv.DictReader(f))


def test_the_job_prints_the_table_and_writes_everything(job):
    out, stdout = job
    assert "| measurement | range (m) | measured (mm) |" in stdout
    assert "measurements made again by the extension's operators agree with the core" in stdout
    assert "warning" not in stdout
    for f in ("calibration/rig.json", "calibration/report.md", "rectified/bar/rectification.json",
              "rectified/specimens/preview.png", "measurements.csv", "summary.md", "flat_port_pair.blend",
              "surfaces/specimens/0000.ply", "surfaces/specimens/0003.ply"):
        assert (out / f).is_file(), f
    table = rows(out)
    assert {r["kind"] for r in table} == {"length", "height"}
    lengths = [r for r in table if r["kind"] == "length"]
    err = np.array([float(r["error_mm"]) for r in lengths])
    pinhole = np.array([float(r["pinhole_a_mm"]) - float(r["true_mm"]) for r in lengths])
    assert np.mean(np.abs(err)) / 500 * 100 < 0.5  # % of the 500 mm bar
    assert np.sqrt(np.mean(err**2)) < np.sqrt(np.mean(pinhole**2))  # refraction modelled beats absorbing it
    heights = np.array([float(r["error_mm"]) for r in table if r["kind"] == "height"])
    assert np.mean(np.abs(heights)) < 0.2 and np.max(np.abs(heights)) < 0.5  # tops and plate fitted to the images
    z = np.array([float(r["error_mm"]) / float(r["sigma_mm"]) for r in table])
    assert 0.5 < np.sqrt(np.mean(z**2)) < 2.5  # the sigmas are of the right size


def test_the_blend_reopens_and_measuring_goes_on(addon, job):
    out, _ = job
    bpy.ops.wm.open_mainfile(filepath=str(out / "flat_port_pair.blend"))
    s = bpy.context.scene.uw_stereo
    table = rows(out)
    assert len(s.measurements) == len(table)
    for item, r in zip(s.measurements, table):
        assert item.label == r["label"]
        assert item.value_mm == pytest.approx(float(r["value_mm"]), abs=1e-4)
    for name in (names.POINTS, names.LEFT_FRAME, SURFACE):
        assert name in bpy.data.objects
    assert names.SUMMARY_TEXT in bpy.data.texts and len(s.pairs) > 0
    assert len(bpy.data.objects[SURFACE].data.polygons) > 10000
    # each pair's surface in its own collection, one shown (they lie in their own camera frames),
    # its refined points' sigmas as the active colour attribute
    surfaces = bpy.data.collections[names.RECONSTRUCTION].children
    assert bpy.data.objects[SURFACE].data.color_attributes.active_color.name == "sigma_colour"
    assert len(surfaces) >= 2 and [c.name for c in surfaces if not c.hide_render] == [SURFACE]
    other = next(k for k, p in enumerate(s.pairs) if names.surface(set_name(p), p.name) in surfaces and
                 names.surface(set_name(p), p.name) != SURFACE)
    s.active_pair = other  # choosing a pair shows its surface alone
    assert [c.name for c in surfaces if not c.hide_render] == [names.surface(set_name(s.pairs[other]),
                                                                             s.pairs[other].name)]
    assert all(Path(m.left_image).is_file() and Path(m.right_image).is_file() for m in s.measurements)
    first = s.measurements[0]
    value, left, right = first.value_mm, first.left_image, first.right_image  # (adding may move the items)
    points = "; ".join(" ".join(map(str, q)) for q in json.loads(first.pixels_json))
    bpy.ops.uw_stereo.measure_length(left_image=left, right_image=right, points=points, label="again",
                                     point_sigmas="0.1 0.1")
    again = s.measurements[len(s.measurements) - 1]
    assert again.label == "again" and again.value_mm == pytest.approx(value, abs=1e-6)


def test_the_job_reports_bad_input_in_one_line(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "uw_job.py"), str(tmp_path)], cwd=REPO,
                       check=False, capture_output=True, text=True)
    assert r.returncode == 2 and "no project.json" in r.stderr and "Traceback" not in r.stderr
