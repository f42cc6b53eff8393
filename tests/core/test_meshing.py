"""The watertight option (reconstruction/meshing.py, ``reconstruct --watertight``): pycolmap's
Poisson mesh of a refined sample surface fills its holes and stays on the renders' true plate."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
from conftest import REPO

from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import load_grey
from uw_stereo_addon.imaging.specimens import Specimens
from uw_stereo_addon.io.ply import read_ply
from uw_stereo_addon.reconstruction.dense import reconstruct_adaptive
from uw_stereo_addon.reconstruction.meshing import watertight

SPECIMENS = REPO / "sample_projects" / "flat_port_pair" / "specimens"


def test_the_watertight_mesh_fills_a_hole_and_stays_on_the_plate():
    """A 40 mm hole cut into the refined surface of a sample pair (on the plate, off the specimens):
    the Poisson mesh covers it, within 0.83 mm of the true plate (measured); everywhere else it
    stays on the plate as the dense points do (measured: dense 0.073 mm median, the mesh 0.062 mm,
    offset -0.03 mm)."""
    gt = json.loads((SPECIMENS / "ground_truth.json").read_text())
    rig = StereoRig.from_dict(gt["rig"])
    image = gt["images"][0]
    left, right = load_grey(SPECIMENS / "left" / image["name"]), load_grey(SPECIMENS / "right" / image["name"])
    surface, _ = reconstruct_adaptive(rig, left, right, (0.6, 1.2))
    R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
    centre = np.array([0.16, 0.15])  # target frame: between the specimens (the nearest base is 50 mm away)
    outside = np.hypot(*((surface.points - t) @ R)[:, :2].T - centre[:, None]) > 0.02
    index = np.cumsum(outside) - 1
    kept = np.all(outside[surface.faces], axis=1)
    holed = dataclasses.replace(surface, points=surface.points[outside], grey=surface.grey[outside],
                                pixels_left=surface.pixels_left[outside], gap_m=surface.gap_m[outside],
                                sigma_m=surface.sigma_m[outside], faces=index[surface.faces[kept]])
    points, faces, grey = watertight(holed)
    assert len(points) == len(grey) > 10000 and faces.max() < len(points)
    X = (points - t) @ R
    in_hole = np.hypot(*X[:, :2].T - centre[:, None]) < 0.015
    assert in_hole.sum() > 50 and np.max(np.abs(X[in_hole, 2])) < 1.5e-3  # filled, along the plate (0.83 mm)
    plate = Specimens()
    free = np.all([np.hypot(X[:, 0] - x, X[:, 1] - y) > r + 0.01 for x, y, _, r in plate.cones + plate.domes], axis=0)
    on = free & np.all((X[:, :2] > 0.01) & (X[:, :2] < np.array(plate.plate_m) - 0.01), axis=1)
    assert on.sum() > 10000
    assert np.median(np.abs(X[on, 2])) < 0.12e-3 and abs(np.median(X[on, 2])) < 0.06e-3


def test_reconstruct_watertight_from_the_command_line(tmp_path):
    gt = json.loads((SPECIMENS / "ground_truth.json").read_text())
    rig_file = StereoRig.from_dict(gt["rig"]).save_json(tmp_path / "rig.json")
    out = tmp_path / "mesh.ply"
    run = subprocess.run([sys.executable, "-m", "uw_stereo_addon", "reconstruct", "--rig", str(rig_file),
                          "--left", str(SPECIMENS / "left" / "0001.png"),
                          "--right", str(SPECIMENS / "right" / "0001.png"),
                          "--range", "0.6", "1.2", "--watertight", "--out", str(out)],
                         capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 0, run.stderr
    assert "watertight (Poisson) mesh" in run.stdout and "rows" in run.stdout
    vertices, faces, sigma = read_ply(out, sigma=True)
    assert len(vertices) > 10000 and len(faces) > len(vertices) and sigma is None
