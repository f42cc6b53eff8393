"""The probe of issue 20, kept: a hostile but realistic user's inputs, each run as the real CLI
(``python -m uw_stereo_addon ...``) on small inputs. Families: bad files (empty, truncated, the wrong
type, binary garbage, UTF-16, a folder where a file is expected and the reverse), bad values
(negative, NaN, infinite or huge sigmas, reversed ranges, steps of 0 or beyond the image, negative
thresholds), pixels outside the image, options that contradict each other, outputs (inside an input,
equal to an input, another command's finished output), symlink loops and dangling links, folders of
the wrong kind. Each must end in exit 2 with one ``error:`` line naming the culprit, no traceback,
nothing written, and (input problems) at once: before any detection or calibration.

These cases are not those of test_bad_input.py and test_nonsense_input.py."""

import json
import os
import shutil
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.geometry.rig import StereoRig

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
HOUSING = ("--target", "chessboard:9x6:60", "--glass-thickness-mm", "8", "25", "--n-glass", "1.492", "1.517")
FAST_S = 5.0  # an input problem is refused before the work: Python's start and the imports only


def cli(*args):
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "uw_stereo_addon", *map(str, args)], cwd=REPO,
                         capture_output=True, text=True, check=False, timeout=300)
    return out, time.perf_counter() - t0


def snapshot(folder):
    """{relative path: (size, mtime_ns)} of everything under ``folder`` (links not followed)."""
    found = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            p = os.path.join(dirpath, name)
            st = os.lstat(p)
            found[os.path.relpath(p, folder)] = (st.st_size, st.st_mtime_ns)
    return found


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Shared read-only inputs: the rig at the images' 800x600 px, a pairs CSV, two short videos,
    a finished `correct` output, links into the sample's sets."""
    root = tmp_path_factory.mktemp("probe")
    rig = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"])
    rig.save_json(root / "rig.json")
    (root / "pairs.csv").write_text("xl,yl,xr,yr\n400,300,380,300\n410,310,390,310\n")
    for side in ("left", "right"):
        writer = cv2.VideoWriter(str(root / f"{side}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
        for k in range(6):
            writer.write(np.full((48, 64, 3), 40 * k, np.uint8))
        writer.release()
    done, _ = cli("video-frames", "--left", root / "left.avi", "--right", root / "right.avi", "--step", "2",
                  "--out", root / "frames")
    assert done.returncode == 0, done.stderr
    return root


@pytest.fixture
def case(data, tmp_path):
    """Runs one refused case: ``case(*args, names=[...], out=path)`` asserts the refusal and that
    nothing under tmp_path or data changed; returns the error line."""
    def run(*args, names=(), out=None, fast=True):
        before = snapshot(tmp_path), snapshot(data)
        proc, seconds = cli(*args)
        assert "Traceback" not in proc.stderr, proc.stderr
        assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
        for name in names:
            assert str(name) in lines[0], (name, lines[0])
        assert (snapshot(tmp_path), snapshot(data)) == before, "something was written"
        if out is not None:
            assert not os.path.lexists(out)
        if fast:
            assert seconds < FAST_S, f"refused only after {seconds:.1f} s"
        return lines[0]
    return run


def tri(data, tmp_path, *extra, rig=None, pairs=None):
    return ("triangulate", "--rig", rig or data / "rig.json", "--pairs", pairs or data / "pairs.csv",
            "--out", tmp_path / "xyz.csv", *extra)


# ---------------------------------------------------------------------- bad files
@pytest.mark.parametrize("content", [b"", b"\x00\xff\x13garbage\x89PNG" * 40, b'{"left": {"K": [[1',
                                     '{"a": 1}'.encode("utf-16")],
                         ids=["empty", "binary", "truncated", "utf16"])
def test_a_rig_file_that_is_not_json_is_named(case, data, tmp_path, content):
    bad = tmp_path / "rig.json"
    bad.write_bytes(content)
    case(*tri(data, tmp_path, rig=bad), names=[bad], out=tmp_path / "xyz.csv")


@pytest.mark.parametrize("content", [b"", b"\x00\x01\x02\xff\xfe" * 50, b"xl,yl,xr,yr\n400,300,38",
                                     b"xl;yl;xr;yr\n1;2;3;4\n"],
                         ids=["empty", "binary", "truncated", "wrong-separator"])
def test_a_pairs_csv_that_is_not_a_table_is_named(case, data, tmp_path, content):
    bad = tmp_path / "pairs.csv"
    bad.write_bytes(content)
    case(*tri(data, tmp_path, pairs=bad), names=[bad], out=tmp_path / "xyz.csv")


def test_a_folder_given_as_the_rig_file(case, data, tmp_path):
    (tmp_path / "rig.json").mkdir()
    case(*tri(data, tmp_path, rig=tmp_path / "rig.json"), names=[tmp_path / "rig.json"], out=tmp_path / "xyz.csv")


def test_a_folder_given_as_a_video(case, data, tmp_path):
    case("video-frames", "--left", tmp_path, "--right", data / "right.avi", "--out", tmp_path / "f",
         names=[tmp_path], out=tmp_path / "f")


def test_a_text_file_given_as_a_video(case, data, tmp_path):
    (tmp_path / "left.avi").write_text("not a video\n")
    case("video-frames", "--left", tmp_path / "left.avi", "--right", data / "right.avi", "--out", tmp_path / "f",
         names=[tmp_path / "left.avi"], out=tmp_path / "f")


def test_a_text_file_given_as_an_image(case, data, tmp_path):
    (tmp_path / "l.png").write_text("not an image\n")
    case("correct", "--rig", data / "rig.json", "--left", tmp_path / "l.png", "--right",
         SAMPLE / "bar" / "right" / "0000.png", "--range", "0.5", "3", "--out", tmp_path / "o",
         names=[tmp_path / "l.png"], out=tmp_path / "o")


def test_a_file_given_as_the_air_set(case, data, tmp_path):
    case("calibrate", "--air", data / "rig.json", "--water", SAMPLE / "water", *HOUSING, "--out", tmp_path / "c",
         names=[data / "rig.json"], out=tmp_path / "c")


def test_a_file_given_as_the_project_folder(case, data, tmp_path):
    case("run", data / "rig.json", "--out", tmp_path / "r", names=[data / "rig.json"], out=tmp_path / "r")


def project_copy(tmp_path):
    """The sample project with its image sets as links (nothing is copied that a refusal needs)."""
    project = tmp_path / "p"
    shutil.copytree(SAMPLE, project, ignore=shutil.ignore_patterns("*.png", "air", "water", "bar", "specimens"))
    for name in ("air", "water", "bar", "specimens"):
        (project / name).symlink_to(SAMPLE / name)
    return project


@pytest.mark.parametrize("content", [b"", '{"kind": "uw_stereo.project"}'.encode("utf-16"), b"\x00\xff" * 30],
                         ids=["empty", "utf16", "binary"])
def test_a_project_json_that_is_not_json_is_named(case, tmp_path, content):
    project = project_copy(tmp_path)
    (project / "project.json").write_bytes(content)
    case("run", project, "--out", tmp_path / "r", names=[project / "project.json"], out=tmp_path / "r")


def test_a_clicks_csv_of_garbage_is_named_before_the_calibration(case, tmp_path):
    project = project_copy(tmp_path)
    (project / "clicks.csv").write_bytes(b"\x00\x01garbage\xff" * 20)
    case("run", project, "--out", tmp_path / "r", names=[project / "clicks.csv"], out=tmp_path / "r")


def test_a_missing_clicks_column_is_named(case, data, tmp_path):
    bad = tmp_path / "clicks.csv"
    bad.write_text("set,pair,measurement,kind,point,x_left,y_left\nbar,0000.png,m,length,a,1,2\n")
    case("measure", "--rig", data / "rig.json", "--clicks", bad, "--sets", f"bar={SAMPLE / 'bar'}",
         "--out", tmp_path / "m.csv", names=[bad], out=tmp_path / "m.csv")


# ---------------------------------------------------------------------- bad values
@pytest.mark.parametrize("sigma", ["nan", "inf", "-inf", "0", "1e400"])
def test_a_pixel_sigma_that_is_not_a_positive_number(case, data, tmp_path, sigma):
    case(*tri(data, tmp_path, f"--pixel-sigma={sigma}"), names=["pixel"], out=tmp_path / "xyz.csv")


def test_a_huge_pixel_sigma_is_refused(case, data, tmp_path):
    case(*tri(data, tmp_path, "--pixel-sigma", "1e12"), names=["pixel"], out=tmp_path / "xyz.csv")


def test_a_nan_pixel_in_the_pairs_is_named(case, data, tmp_path):
    bad = tmp_path / "pairs.csv"
    bad.write_text("xl,yl,xr,yr\n400,300,380,300\nnan,310,390,310\n")
    case(*tri(data, tmp_path, pairs=bad), names=[bad], out=tmp_path / "xyz.csv")


@pytest.mark.parametrize("command", ["correct", "reconstruct", "sfm"])
def test_a_reversed_range_is_refused(case, data, tmp_path, command):
    args = {"correct": ("correct", "--rig", data / "rig.json", "--set", SAMPLE / "bar", "--out", tmp_path / "o"),
            "reconstruct": ("reconstruct", "--rig", data / "rig.json", "--left", SAMPLE / "bar/left/0000.png",
                            "--right", SAMPLE / "bar/right/0000.png", "--out", tmp_path / "o"),
            "sfm": ("sfm", "--rig", data / "rig.json", "--set", SAMPLE / "bar", "--out", tmp_path / "o")}[command]
    case(*args, "--range", "3", "0.5", names=["range"], out=tmp_path / "o")


@pytest.mark.parametrize("step, names", [("0", ["step"]), ("-2", ["step"]), ("5000", ["step", "image"])])
def test_a_reconstruct_step_out_of_range(case, data, tmp_path, step, names):
    case("reconstruct", "--rig", data / "rig.json", "--left", SAMPLE / "bar/left/0000.png", "--right",
         SAMPLE / "bar/right/0000.png", "--range", "0.5", "3", "--step", step, "--out", tmp_path / "o.ply",
         names=names, out=tmp_path / "o.ply")


@pytest.mark.parametrize("extra", [("--max-error-mm", "0"), ("--max-error-mm", "-1"), ("--max-error-mm", "nan"),
                                   ("--max-error-mm", "1", "--watertight")])
def test_a_bad_decimation_error(case, data, tmp_path, extra):
    case("reconstruct", "--rig", data / "rig.json", "--left", SAMPLE / "bar/left/0000.png", "--right",
         SAMPLE / "bar/right/0000.png", "--range", "0.5", "3", *extra, "--out", tmp_path / "o.ply",
         names=["--max-error-mm"], out=tmp_path / "o.ply")


@pytest.mark.parametrize("block", ["0", "4", "-5"])
def test_a_bad_block_size(case, data, tmp_path, block):
    case("reconstruct", "--rig", data / "rig.json", "--left", SAMPLE / "bar/left/0000.png", "--right",
         SAMPLE / "bar/right/0000.png", "--range", "0.5", "3", "--block", block, "--out", tmp_path / "o.ply",
         names=["block"], out=tmp_path / "o.ply")


@pytest.mark.parametrize("step", ["0", "-3"])
def test_a_video_step_below_one(case, data, tmp_path, step):
    case("video-frames", "--left", data / "left.avi", "--right", data / "right.avi", "--step", step,
         "--out", tmp_path / "f", names=["step"], out=tmp_path / "f")


@pytest.mark.parametrize("option", ["--max-sigma-pct", "--max-gap-mm", "--max-range-m"])
@pytest.mark.parametrize("value", ["-1", "nan"])
def test_a_quality_threshold_that_is_negative_or_nan(case, data, tmp_path, option, value):
    case("measure", "--rig", data / "rig.json", "--clicks", SAMPLE / "clicks.csv", "--sets", f"bar={SAMPLE / 'bar'}",
         "--out", tmp_path / "m.csv", option, value, names=[option.lstrip("-").replace("-", "_")],
         out=tmp_path / "m.csv")


@pytest.mark.parametrize("args, names", [
    (("--glass-thickness-mm", "8", "-25"), ["right", "thickness"]),
    (("--n-glass", "0.9", "1.517"), ["left", "n_glass"]),
    (("--n-glass", "nan", "1.517"), ["left", "n_glass"]),
    (("--n-water", "0.5"), ["n_water"]),
    (("--temperature", "500"), ["temperature"]),
], ids=["thickness-right", "n-glass-left", "n-glass-nan", "n-water", "temperature"])
def test_housing_and_water_values_are_refused_before_detection(case, tmp_path, args, names):
    case("calibrate", "--air", SAMPLE / "air", "--water", SAMPLE / "water", *HOUSING, *args, "--out", tmp_path / "c",
         names=names, out=tmp_path / "c")


@pytest.mark.parametrize("args, names", [(("--wavelength", "0"), ["wavelength"]),
                                         (("--temperature", "nan"), ["temperature"])])
def test_water_index_values(case, args, names):
    case("water-index", *args, names=names)


@pytest.mark.parametrize("distance", ["-1", "nan", "inf"])
def test_refraction_table_distances(case, data, distance):
    case("refraction-table", data / "rig.json", "--distances", "1", distance, names=["distance"])


@pytest.mark.parametrize("args, names", [(("--z", "4", "0.5"), ["z"]), (("--points", "0", "5", "5"), ["grid shape"]),
                                         (("--pixel-sigma", "-0.3"), ["pixel"])])
def test_plan_grid_values(case, data, tmp_path, args, names):
    case("plan", "--rig", data / "rig.json", *args, "--no-plots", "--out", tmp_path / "plan", names=names,
         out=tmp_path / "plan")


@pytest.mark.parametrize("alpha", ["2", "-0.5", "nan"])
def test_a_correct_alpha_outside_0_1(case, data, tmp_path, alpha):
    case("correct", "--rig", data / "rig.json", "--set", SAMPLE / "bar", "--range", "0.5", "3", "--alpha", alpha,
         "--out", tmp_path / "o", names=["alpha"], out=tmp_path / "o")


# ---------------------------------------------------------------------- pixels outside the image
def test_an_end_outside_the_image_in_a_points_csv(case, data, tmp_path):
    bad = tmp_path / "ends.csv"
    bad.write_text("xl1,yl1,xr1,yr1,xl2,yl2,xr2,yr2\n300,300,280,300,-10000,310,390,310\n")
    case("measure", "--rig", data / "rig.json", "--points", bad, "--out", tmp_path / "m.csv",
         names=[bad, "outside"], out=tmp_path / "m.csv")


def test_a_click_outside_the_image_is_refused_before_the_calibration(case, tmp_path):
    project = project_copy(tmp_path)
    lines = (project / "clicks.csv").read_text().splitlines()
    fields = lines[1].split(",")
    fields[6] = "5000.0"
    lines[1] = ",".join(fields)
    (project / "clicks.csv").write_text("\n".join(lines) + "\n")
    case("run", project, "--out", tmp_path / "r", names=["bar (0000)", "left click 1", "outside"],
         out=tmp_path / "r")


def test_a_click_outside_the_image_in_measure(case, data, tmp_path):
    bad = tmp_path / "clicks.csv"
    lines = (SAMPLE / "clicks.csv").read_text().splitlines()
    fields = lines[1].split(",")
    fields[8] = "-900"
    lines[1] = ",".join(fields)
    bad.write_text("\n".join(lines) + "\n")
    case("measure", "--rig", data / "rig.json", "--clicks", bad, "--sets", f"bar={SAMPLE / 'bar'}",
         f"specimens={SAMPLE / 'specimens'}", "--out", tmp_path / "m.csv", names=["bar (0000)", "right click 1", "outside"],
         out=tmp_path / "m.csv")


# ---------------------------------------------------------------------- options that contradict each other
def test_correct_set_and_single_pair_together(case, data, tmp_path):
    case("correct", "--rig", data / "rig.json", "--set", SAMPLE / "bar", "--left", SAMPLE / "bar/left/0000.png",
         "--right", SAMPLE / "bar/right/0000.png", "--range", "0.5", "3", "--out", tmp_path / "o",
         names=["--set", "--left"], out=tmp_path / "o")


def test_correct_left_without_right(case, data, tmp_path):
    case("correct", "--rig", data / "rig.json", "--left", SAMPLE / "bar/left/0000.png", "--range", "0.5", "3",
         "--out", tmp_path / "o", names=["--right"], out=tmp_path / "o")


def test_measure_points_and_clicks_together(case, data, tmp_path):
    case("measure", "--rig", data / "rig.json", "--points", data / "pairs.csv", "--clicks", SAMPLE / "clicks.csv",
         "--out", tmp_path / "m.csv", names=["--points", "--clicks"], out=tmp_path / "m.csv")


def test_video_flash_and_offset_together(case, data, tmp_path):
    case("video-frames", "--left", data / "left.avi", "--right", data / "right.avi", "--flash", "--offset", "3",
         "--out", tmp_path / "f", names=["--flash", "--offset"], out=tmp_path / "f")


def test_plan_without_a_rig_or_design(case, tmp_path):
    case("plan", "--out", tmp_path / "plan", names=["--rig", "--design"], out=tmp_path / "plan")


# ---------------------------------------------------------------------- outputs
def test_out_equal_to_the_input_set(case, data, tmp_path):
    shutil.copytree(SAMPLE / "bar", tmp_path / "bar")
    case("correct", "--rig", data / "rig.json", "--set", tmp_path / "bar", "--range", "0.5", "3", "--out",
         tmp_path / "bar", "--overwrite", names=[tmp_path / "bar"])


def test_out_inside_the_input_set(case, data, tmp_path):
    shutil.copytree(SAMPLE / "bar", tmp_path / "bar")
    case("correct", "--rig", data / "rig.json", "--set", tmp_path / "bar", "--range", "0.5", "3", "--out",
         tmp_path / "bar" / "left" / "corrected", names=[tmp_path / "bar"], out=tmp_path / "bar/left/corrected")


def test_out_inside_the_calibration_set(case, tmp_path):
    shutil.copytree(SAMPLE / "air", tmp_path / "air")
    case("calibrate", "--air", tmp_path / "air", "--water", SAMPLE / "water", *HOUSING, "--out",
         tmp_path / "air" / "cal", names=[tmp_path / "air"], out=tmp_path / "air/cal")


def test_triangulate_out_equal_to_its_pairs_with_overwrite(case, data, tmp_path):
    pairs = tmp_path / "pairs.csv"
    shutil.copy(data / "pairs.csv", pairs)
    case(*tri(data, tmp_path, "--overwrite", pairs=pairs)[:-3], "--out", pairs, "--overwrite", names=[pairs])


def test_export_yaml_over_its_rig_with_overwrite(case, data, tmp_path):
    rig = tmp_path / "rig.json"
    shutil.copy(data / "rig.json", rig)
    case("export-yaml", rig, rig, "--overwrite", names=[rig])


def test_the_finished_output_of_another_command_without_overwrite(case, data, tmp_path):
    frames = tmp_path / "frames"
    shutil.copytree(data / "frames", frames)
    case("correct", "--rig", data / "rig.json", "--set", SAMPLE / "bar", "--range", "0.5", "3", "--out", frames,
         names=[frames, "already exists"])


def test_the_finished_output_of_another_command_with_overwrite(case, data, tmp_path):
    frames = tmp_path / "frames"
    shutil.copytree(data / "frames", frames)
    case("correct", "--rig", data / "rig.json", "--set", SAMPLE / "bar", "--range", "0.5", "3", "--out", frames,
         "--overwrite", names=[frames, "video-frames"])


# ---------------------------------------------------------------------- links
def test_a_dangling_link_as_the_rig(case, data, tmp_path):
    link = tmp_path / "rig.json"
    link.symlink_to(tmp_path / "gone.json")
    case(*tri(data, tmp_path, rig=link), names=[link], out=tmp_path / "xyz.csv")


def test_a_looping_link_as_the_pairs(case, data, tmp_path):
    link = tmp_path / "pairs.csv"
    link.symlink_to(link)
    case(*tri(data, tmp_path, pairs=link), names=[link, "loop"], out=tmp_path / "xyz.csv")


def test_a_dangling_link_as_the_water_set(case, tmp_path):
    link = tmp_path / "water"
    link.symlink_to(tmp_path / "gone")
    case("calibrate", "--air", SAMPLE / "air", "--water", link, *HOUSING, "--out", tmp_path / "c",
         names=[link], out=tmp_path / "c")


def test_a_looping_link_as_the_project(case, tmp_path):
    link = tmp_path / "p"
    link.symlink_to(link)
    case("run", link, "--out", tmp_path / "r", names=[link, "loop"], out=tmp_path / "r")


def test_a_looping_link_as_a_video(case, data, tmp_path):
    link = tmp_path / "l.avi"
    link.symlink_to(link)
    case("video-frames", "--left", link, "--right", data / "right.avi", "--out", tmp_path / "f",
         names=[link, "loop"], out=tmp_path / "f")


# ---------------------------------------------------------------------- folders and files of the wrong kind
def test_run_on_a_survey_folder(case, tmp_path):
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "survey.json").write_text(json.dumps({"kind": "uw_stereo.survey", "schema_version": 1}))
    case("run", folder, "--out", tmp_path / "r", names=[folder], out=tmp_path / "r")


def test_survey_on_a_project_folder(case, tmp_path):
    project = project_copy(tmp_path)
    case("survey", project, "--out", tmp_path / "r", names=[project], out=tmp_path / "r")


def test_run_on_a_project_json_of_another_kind(case, tmp_path):
    project = project_copy(tmp_path)
    d = json.loads((project / "project.json").read_text())
    d["kind"] = "uw_stereo.survey"
    (project / "project.json").write_text(json.dumps(d))
    case("run", project, "--out", tmp_path / "r", names=[project / "project.json", "uw_stereo.survey"],
         out=tmp_path / "r")


def test_a_project_json_given_as_the_rig(case, data, tmp_path):
    case(*tri(data, tmp_path, rig=SAMPLE / "project.json"), names=[SAMPLE / "project.json"],
         out=tmp_path / "xyz.csv")


def test_a_rig_given_as_a_plan_design(case, data, tmp_path):
    case("plan", "--design", data / "rig.json", "--no-plots", "--out", tmp_path / "plan", names=[data / "rig.json"],
         out=tmp_path / "plan")


# ---------------------------------------------------------------------- help
@pytest.mark.parametrize("command", ["run", "refraction-table", "export-yaml", "calibrate", "correct", "triangulate",
                                     "measure", "reconstruct", "sfm", "survey", "video-frames", "plan",
                                     "plan-calibration", "water-index"])
def test_every_command_prints_its_help(command):
    """`measure --help` was a ValueError traceback (a bare '%' in an option's help)."""
    proc, _ = cli(command, "--help")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr and "--" in proc.stdout, proc.stderr
