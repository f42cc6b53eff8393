"""Surveys on Dask: the sample's two rendered sets (10 pairs) as a survey; the same outputs bit for
bit with 1 worker, 2 workers and a scheduler reached by its address; killed twice and rerun, the
same outputs as an uninterrupted run; the detections measured as `measure --detections` measures
them; bad survey folders refused before any work."""

import json
import re
import shutil
import signal
import subprocess
import sys
import time

from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.errors import UWStereoError
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.io.files import OutputExistsError
from uw_stereo_addon.measurement.dataset import read_dataset
from uw_stereo_addon.survey.folder import load_survey
from uw_stereo_addon.survey.job import run_survey

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
PAIRS = 10


@pytest.fixture(scope="module")
def survey_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("survey")
    for name in ("bar", "specimens"):
        (folder / name).symlink_to(SAMPLE / name)
    StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(folder / "rig.json")
    shutil.copy(SAMPLE / "detections.json", folder / "detections.json")
    (folder / "survey.json").write_text(json.dumps({
        "kind": "uw_stereo.survey", "schema_version": 1, "name": "sample", "rig": "rig.json",
        "sets": ["bar", "specimens"], "range_m": [0.5, 3.5], "step_px": 4,
        "detections": {"file": "detections.json", "refine": "corner"}}))
    return folder


def outputs(out) -> dict:
    """{relative path: bytes} of every file a survey wrote."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(survey_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "out"
    result = run_survey(load_survey(survey_dir), out, workers=1, progress=lambda msg: None)
    assert result["pairs"] == PAIRS and result["failed"] == 0 and result["measurements"] == 6
    return outputs(out)


def test_two_workers_and_a_scheduler_address_give_the_same_bits(survey_dir, reference, tmp_path):
    from distributed import LocalCluster

    run_survey(load_survey(survey_dir), tmp_path / "two", workers=2, progress=lambda msg: None)
    assert outputs(tmp_path / "two") == reference
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cluster:
        run_survey(load_survey(survey_dir), tmp_path / "remote", scheduler=cluster.scheduler_address,
                   progress=lambda msg: None)
    assert outputs(tmp_path / "remote") == reference


def test_killed_twice_and_rerun_gives_the_same_outputs(survey_dir, reference, tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "uw_stereo_addon", "survey", str(survey_dir), "--out", str(out), "--workers", "2"]
    for finished, how in ((2, signal.SIGKILL), (5, signal.SIGINT)):
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while len(list(out.glob("pairs/*/*.json"))) < finished and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(how)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode != 0 and "Traceback" not in err, err
        assert len(list(out.glob("pairs/*/*.json"))) < PAIRS  # it was stopped mid-way
    again = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=False)
    assert again.returncode == 0, again.stderr
    before = int(re.search(r"(\d+) finished before", again.stdout).group(1))
    assert 5 <= before < PAIRS and outputs(out) == reference  # the finished pairs were kept, not redone


def test_a_model_of_each_set_with_its_surfaces_merged_in_z_up(survey_dir, reference, tmp_path):
    """survey.json's "model": each set's pairs in one model (the sample's specimen set: its 4 pairs
    overlap; the bar set's do not, and that is said), made from the finished pairs of the same
    survey (the setting is not in the fingerprint). Against the renders' truth: the model's points
    on the plate to 0.06 mm median, and the merged surfaces (fast path, in Z-up world) as close to
    the true plate as each pair's own surface is in its own true frame (0.56 mm median: the merge
    adds less than 0.05 mm), and the fused mesh one surface over the plate (a third of the merged
    mesh's area, the four pairs' overlaps in one) and closer to it (0.34 mm median); the world is Z
    up (the plate ahead along +Y, its up +Z)."""
    from uw_stereo_addon.geometry.world import world_from_rig
    from uw_stereo_addon.imaging.specimens import Specimens
    from uw_stereo_addon.io.ply import read_surface

    folder, out = tmp_path / "s", tmp_path / "out"
    shutil.copytree(survey_dir, folder, symlinks=True)
    d = json.loads((folder / "survey.json").read_text())
    (folder / "survey.json").write_text(json.dumps(dict(d, model=True)))
    for name, data in reference.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    result = run_survey(load_survey(folder), out, progress=lambda msg: None)
    assert result["done_before"] == PAIRS
    models = {m["set"]: m for m in result["models"]}
    assert "COLMAP found no model" in models["bar"]["error"]
    assert models["specimens"]["registered"] == ["0000.png", "0001.png", "0002.png", "0003.png"]
    summary = (out / "summary.md").read_text()
    assert "model of set specimens: 4 of 4 pairs registered" in summary and "model of set bar: none" in summary

    gt = json.loads((SAMPLE / "specimens" / "ground_truth.json").read_text())
    plate = Specimens()

    def plate_error(X, image):  # height above the true plate (m) of points X in that pair's left frame
        R, t = np.array(image["left_from_target"]["R"]), np.array(image["left_from_target"]["t_m"])
        P = (X - t) @ R
        on = (P[:, 0] > 0.01) & (P[:, 0] < 0.39) & (P[:, 1] > 0.01) & (P[:, 1] < 0.29)
        return (P[:, 2] - plate.height(P[:, 0], P[:, 1]))[on]

    ref = next(i for i in gt["images"] if i["name"].startswith(models["specimens"]["reference_pair"]))
    model_points = read_surface(out / "model" / "specimens" / "points.ply").points
    assert np.median(np.abs(plate_error(model_points, ref))) < 0.06e-3
    merged = read_surface(out / "model" / "specimens" / "merged_points.ply")
    pair_ply = {i["name"]: out / "pairs" / "specimens" / f"{Path(i['name']).stem}.ply" for i in gt["images"]}
    own = np.concatenate([plate_error(read_surface(pair_ply[i["name"]]).points, i) for i in gt["images"]])
    assert len(merged.points) == sum(len(read_surface(p).points) for p in (out / "pairs" / "specimens").glob("*.ply"))
    e_merged = plate_error(merged.points @ world_from_rig()[:3, :3], ref)
    assert abs(np.median(np.abs(e_merged)) - np.median(np.abs(own))) < 0.05e-3 and np.median(np.abs(own)) < 1e-3
    assert np.median(merged.points[:, 1]) > 0.5 and abs(np.median(merged.points[:, 2])) < 0.2  # ahead, level
    mesh = read_surface(out / "model" / "specimens" / "merged_mesh.ply")
    assert len(mesh.faces) > 0 and np.median(np.abs(plate_error(mesh.points @ world_from_rig()[:3, :3], ref))) < 1e-3
    fused = read_surface(out / "model" / "specimens" / "fused_mesh.ply")
    e_fused = plate_error(fused.points @ world_from_rig()[:3, :3], ref)
    def area(m):  # m^2
        a, b, c = (m.points[m.faces[:, k]] for k in range(3))
        return np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 2

    # one surface where the pairs overlap (the merged mesh has each of the 4 pairs' side by side), over the
    # whole plate, and closer to it than the pairs' own surfaces (the overlaps averaged)
    assert 0.9 * 0.4 * 0.3 < area(fused) < 0.5 * area(mesh)
    assert np.median(np.abs(e_fused)) < 0.75 * np.median(np.abs(e_merged))
    before = outputs(out)
    run_survey(load_survey(folder), out, progress=lambda msg: None)  # a rerun keeps the finished model
    assert outputs(out) == before


def test_one_joined_model_of_all_the_sets(survey_dir, reference, tmp_path):
    """survey.json's "model": "joined": the pairs of every set in one model (model/all_sets/), named
    <set>/<pair> (both sets name theirs 0000.png...): the specimen set's 4 pairs registered, the bar
    set's 6 (which overlap nothing) listed as not registered, and the model's points on the plate as
    the set's own model puts them (under 0.06 mm median); a set named all_sets is refused."""
    from uw_stereo_addon.imaging.specimens import Specimens
    from uw_stereo_addon.io.ply import read_surface

    folder, out = tmp_path / "s", tmp_path / "out"
    shutil.copytree(survey_dir, folder, symlinks=True)
    d = json.loads((folder / "survey.json").read_text())
    (folder / "survey.json").write_text(json.dumps(dict(d, model="joined")))
    for name, data in reference.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    result = run_survey(load_survey(folder), out, progress=lambda msg: None)
    [model] = result["models"]
    assert model["set"] == "all_sets" and model["reference_pair"] == "specimens/0000.png"
    assert model["registered"] == [f"specimens/000{k}.png" for k in range(4)]
    assert model["not_registered"] == [f"bar/000{k}.png" for k in range(6)]
    assert "model of all sets: 4 of 10 pairs registered" in (out / "summary.md").read_text()
    gt = json.loads((SAMPLE / "specimens" / "ground_truth.json").read_text())
    ref = next(i for i in gt["images"] if i["name"] == "0000.png")
    R, t = np.array(ref["left_from_target"]["R"]), np.array(ref["left_from_target"]["t_m"])
    P = (read_surface(out / "model" / "all_sets" / "points.ply").points - t) @ R
    on = (P[:, 0] > 0.01) & (P[:, 0] < 0.39) & (P[:, 1] > 0.01) & (P[:, 1] < 0.29)
    assert on.mean() > 0.5 and np.median(np.abs(P[on, 2] - Specimens().height(P[on, 0], P[on, 1]))) < 0.06e-3
    assert (out / "model" / "all_sets" / "fused_mesh.ply").is_file()
    (folder / "all_sets").symlink_to(SAMPLE / "bar")
    (folder / "survey.json").write_text(json.dumps(dict(d, model="joined", sets=["bar", "all_sets"])))
    with pytest.raises(UWStereoError, match="a set is named all_sets"):
        load_survey(folder)


def test_detections_are_measured_as_the_measure_command_does(survey_dir, reference, tmp_path):
    (tmp_path / "m.csv").write_bytes(reference["measurements.csv"])
    survey = {r.pair: r.value_mm for r in read_dataset(tmp_path / "m.csv")}
    cmd = [sys.executable, "-m", "uw_stereo_addon", "measure", "--rig", str(survey_dir / "rig.json"), "--detections",
           str(survey_dir / "detections.json"), "--sets", f"bar={survey_dir / 'bar'}", "--refine", "corner",
           "--out", str(tmp_path / "cli.csv")]
    assert subprocess.run(cmd, cwd=REPO, capture_output=True, check=False).returncode == 0
    cli = {r.pair: r.value_mm for r in read_dataset(tmp_path / "cli.csv")}
    assert survey.keys() == cli.keys() and len(cli) == 6
    assert all(abs(survey[k] - cli[k]) < 1e-9 for k in cli)


def test_an_output_folder_of_another_survey_is_refused(survey_dir, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="not a survey's output folder"):
        run_survey(load_survey(survey_dir), out, progress=lambda msg: None)
    assert (out / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("change, message", [
    ({"sets": []}, "'sets' must be a list"),
    ({"sets": ["bar", "bar"]}, "name a set twice"),
    ({"range_m": [3.0, 0.5]}, "0 < near < far"),
    ({"step_px": 0}, "step_px must be a whole number"),
    ({"rig": "nowhere.json"}, "nowhere.json"),
    ({"detections": {"file": "nowhere.json"}}, "does not exist"),
    ({"quality": {"max_speed": 1}}, "quality must be"),
    ({"sets": ["bar", "missing"]}, "missing"),
    ({"kind": "uw_stereo.project"}, "not a uw-stereo survey"),
    ({"colour": "red"}, "unknown setting"),
    ({"model": "yes"}, "model must be true"),
])
def test_bad_survey_folders_are_refused_before_any_work(survey_dir, tmp_path, change, message):
    folder = tmp_path / "s"
    shutil.copytree(survey_dir, folder, symlinks=True)
    d = json.loads((folder / "survey.json").read_text())
    d.update(change)
    (folder / "survey.json").write_text(json.dumps(d))
    with pytest.raises(UWStereoError, match=message):
        run_survey(load_survey(folder), tmp_path / "out", progress=lambda msg: None)
    assert not (tmp_path / "out").exists()


def test_a_survey_of_videos(tmp_path):
    """A survey of a video pair: its frames extracted into the output (every frame, offset 0) and
    reconstructed as the image sets are; a rerun keeps the extracted frames."""
    import cv2

    folder = tmp_path / "s"
    folder.mkdir()
    for side in ("left", "right"):
        writer = cv2.VideoWriter(str(folder / f"{side}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 5, (800, 600))
        for image in sorted((SAMPLE / "bar" / side).glob("*.png")):
            writer.write(cv2.imread(str(image)))
        writer.release()
    StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(folder / "rig.json")
    (folder / "survey.json").write_text(json.dumps({
        "kind": "uw_stereo.survey", "rig": "rig.json", "range_m": [1.5, 3.5], "step_px": 8,
        "videos": [{"name": "drop", "left": "left.avi", "right": "right.avi", "step": 1}]}))
    said = []
    result = run_survey(load_survey(folder), tmp_path / "out", workers=1, progress=said.append)
    assert result["pairs"] == 6 and result["failed"] == 0
    assert any(line.startswith("video drop: 6 frame pairs") for line in said)
    assert len(list((tmp_path / "out" / "pairs" / "drop").glob("frame_*.ply"))) == 6
    said.clear()
    run_survey(load_survey(folder), tmp_path / "out", workers=1, progress=said.append)
    assert not any(line.startswith("video ") for line in said) and "6 finished before" in said[0]
    d = json.loads((folder / "survey.json").read_text())
    d["videos"][0].update(flash=True)
    (folder / "survey.json").write_text(json.dumps(d))
    with pytest.raises(UWStereoError, match="give one of offset, flash and audio"):
        d["videos"][0]["offset"] = 2
        (folder / "survey.json").write_text(json.dumps(d))
        load_survey(folder)


def test_the_known_dask_cancel_noise_is_dropped_and_nothing_else():
    """distributed 2026.11's sync() logs a NameError from its cancel callback when a Ctrl-C lands
    before its future exists (seen once in CI's kill test); only that record is dropped."""
    import logging
    import sys

    from uw_stereo_addon.survey.job import _DaskCancelNoise

    def record_of(filename: str, name: str) -> logging.LogRecord:
        scope = {}
        exec(compile(f"def {name}():\n    return future\n", filename, "exec"), scope)
        try:
            scope[name]()
        except NameError:
            info = sys.exc_info()
        return logging.LogRecord("tornado.application", logging.ERROR, __file__, 1, "Exception in callback", (), info)

    noise = _DaskCancelNoise()
    assert not noise.filter(record_of("/venv/lib/python3.11/site-packages/distributed/utils.py", "cancel"))
    assert noise.filter(record_of("/venv/lib/python3.11/site-packages/distributed/utils.py", "other"))
    assert noise.filter(record_of("/somewhere/else.py", "cancel"))
    assert noise.filter(logging.LogRecord("tornado.application", logging.ERROR, __file__, 1, "plain", (), None))
