"""Bad input is a named error, not a traceback: each case below ended in an unhandled exception
(exit 1) before, several of them only after the calibration's 20-40 s. Each command must now refuse it
with one ``error:`` line naming the file, the field or line (and the side), exit 2, before any work."""

import json
import os
import shutil
import struct
import subprocess
import sys
import time
import zlib

import cv2
import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon import CameraModelError, ImageSetError, PinholeCamera, RigFileError, UWStereoError
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.imaging.imagesets import load_grey, read_stereo_set
from uw_stereo_addon.io.files import OutputFolderError, prepare_output_folder
from uw_stereo_addon.project.config import ProjectError, read_truth
from uw_stereo_addon.reconstruction.uncertainty import calibration_covariance

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
HOUSING = ("--target", "chessboard:9x6:60", "--glass-thickness-mm", "8", "25", "--n-glass", "1.492", "1.517")
HUGE = 10**400  # a JSON integer beyond the float range


def cli(*args):
    """Run the CLI; (completed process, seconds it took)."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "uw_stereo_addon", *map(str, args)], cwd=REPO,
                         capture_output=True, text=True, check=False)
    return out, time.perf_counter() - t0


def refused(out, *names):
    """Exit 2 with one line ``error: ...`` that names each of ``names``; the line, for more checks."""
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """The inputs the cases share: a file to put outputs under, the sample rig at the sample images'
    800x600 px, two short videos."""
    root = tmp_path_factory.mktemp("bad_input")
    (root / "a_file").write_text("not a folder\n")
    StereoRig.load_json(SAMPLE / "rig.json").scaled(0.5).save_json(root / "rig800.json")
    for side in ("left", "right"):
        writer = cv2.VideoWriter(str(root / f"{side}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
        for k in range(6):
            writer.write(np.full((48, 64, 3), 40 * k, np.uint8))
        writer.release()
    return root


def rig_file(path, change):
    """The sample rig as JSON with ``change(dict)`` applied, written to ``path``."""
    d = json.loads((SAMPLE / "rig.json").read_text())
    change(d)
    path.write_text(json.dumps(d))
    return path


# ---------------------------------------------------------------------- the output folder
def out_commands(data, out):
    """Each command that writes a folder, with ``out`` as its --out."""
    return {
        "run": ("run", SAMPLE, "--out", out),
        "calibrate": ("calibrate", "--air", SAMPLE / "air", "--water", SAMPLE / "water", *HOUSING, "--out", out),
        "correct": ("correct", "--rig", data / "rig800.json", "--set", SAMPLE / "bar", "--out", out),
        "sfm": ("sfm", "--rig", data / "rig800.json", "--set", SAMPLE / "bar", "--range", "0.5", "3", "--out", out),
        "video-frames": ("video-frames", "--left", data / "left.avi", "--right", data / "right.avi", "--step", "2",
                         "--out", out),
    }


@pytest.mark.parametrize("command", ["run", "calibrate", "correct", "sfm", "video-frames"])
def test_an_out_folder_under_a_file_is_refused_before_any_work(data, command):
    """``--out a_file/sub`` cannot be made (what a read-only folder is for root, who ignores the
    permissions): refused at once, naming the file in the way; run and calibrate did the whole
    calibration first."""
    out, seconds = cli(*out_commands(data, data / "a_file" / "sub")[command])
    refused(out, data / "a_file", "is a file")
    assert seconds < 10, f"refused only after {seconds:.0f} s"


@pytest.mark.parametrize("command", ["calibrate", "sfm"])
def test_an_out_folder_that_is_a_file_is_refused_before_any_work(data, command):
    out, seconds = cli(*out_commands(data, data / "a_file")[command])
    refused(out, data / "a_file", "is a file, not a folder")
    assert seconds < 10, f"refused only after {seconds:.0f} s"
    assert (data / "a_file").read_text() == "not a folder\n"


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into read-only folders; the case under a file stands in for it")
def test_a_read_only_out_folder_is_refused(data, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        with pytest.raises(OutputFolderError, match="cannot write into the output folder"):
            prepare_output_folder(locked)
        out, _ = cli(*out_commands(data, locked / "sub")["video-frames"])
        refused(out, locked / "sub", "cannot make the output folder")
    finally:
        locked.chmod(0o755)


def test_the_output_folder_helper(tmp_path):
    made = prepare_output_folder(tmp_path / "a" / "b")
    assert made.is_dir() and list(made.iterdir()) == []  # nothing left by the write check
    assert prepare_output_folder(made) == made
    (tmp_path / "f").write_text("")
    for bad in (tmp_path / "f", tmp_path / "f" / "sub" / "deeper"):
        with pytest.raises(OutputFolderError, match=str(tmp_path / "f")):
            prepare_output_folder(bad)
    assert issubclass(OutputFolderError, UWStereoError)


# ---------------------------------------------------------------------- numbers in JSON
@pytest.mark.parametrize("field, change", [
    ("left.K", lambda d: d["left"]["K"][0].__setitem__(0, HUGE)),
    ("right.port.n_glass", lambda d: d["right"]["port"].__setitem__("n_glass", HUGE)),
    ("left.distortion.coefficients[0]", lambda d: d["left"]["distortion"]["coefficients"].__setitem__(0, HUGE)),
    ("right_from_left.T_m", lambda d: d["right_from_left"]["T_m"].__setitem__(0, -HUGE)),
])
def test_a_huge_integer_in_a_rig_file_is_named(tmp_path, field, change):
    path = rig_file(tmp_path / "rig.json", change)
    refused(cli("refraction-table", path)[0], path, field)
    with pytest.raises(RigFileError, match=field.replace("[", r"\[")):
        StereoRig.load_json(path)


def test_an_integer_of_thousands_of_digits_in_a_rig_file_is_refused(tmp_path):
    path = tmp_path / "rig.json"
    text = (SAMPLE / "rig.json").read_text()
    path.write_text(text.replace('"schema_version": 1', '"schema_version": 1' + "0" * 5000))
    with pytest.raises(RigFileError, match="rig.json"):
        StereoRig.load_json(path)


def project_copy(tmp_path, change=None, truth=None):
    """A project folder with the sample's sets (linked), clicks and project.json (``change`` applied)
    and, given ``truth``, that truth.json."""
    folder = tmp_path / "project"
    folder.mkdir()
    for name in ("air", "water", "bar", "specimens"):
        (folder / name).symlink_to(SAMPLE / name, target_is_directory=True)
    shutil.copy(SAMPLE / "clicks.csv", folder)
    d = json.loads((SAMPLE / "project.json").read_text())
    d.pop("surfaces")
    if change:
        change(d)
    (folder / "project.json").write_text(json.dumps(d))
    (folder / "truth.json").write_text(json.dumps(truth if truth is not None else
                                                  json.loads((SAMPLE / "truth.json").read_text())))
    return folder


def test_a_huge_integer_in_project_json_is_named(tmp_path):
    folder = project_copy(tmp_path, lambda d: d["housings"]["right"].__setitem__("glass_thickness_mm", HUGE))
    refused(cli("run", folder, "--out", tmp_path / "out")[0], folder / "project.json", "housings: right",
            "glass_thickness_mm")
    d = json.loads((folder / "project.json").read_text())
    d["housings"]["right"]["glass_thickness_mm"] = 25.0
    d["water"]["temperature_c"] = -HUGE
    (folder / "project.json").write_text(json.dumps(d))
    refused(cli("run", folder, "--out", tmp_path / "out")[0], folder / "project.json", "water: temperature_c")


# ---------------------------------------------------------------------- truth.json
def test_a_non_numeric_value_mm_in_truth_json_is_refused_before_the_calibration(tmp_path):
    truth = json.loads((SAMPLE / "truth.json").read_text())
    truth["measurements"]["bar (0002)"]["value_mm"] = "five hundred"
    folder = project_copy(tmp_path, truth=truth)
    out, seconds = cli("run", folder, "--out", tmp_path / "out")
    refused(out, folder / "truth.json", "bar (0002)", "value_mm", "five hundred")
    assert seconds < 10, f"refused only after {seconds:.0f} s"
    for bad in (None, True, [500], HUGE, float("nan")):
        truth["measurements"]["bar (0002)"]["value_mm"] = bad
        (folder / "truth.json").write_text(json.dumps(truth))
        with pytest.raises(ProjectError, match=r"bar \(0002\): value_mm"):
            read_truth(folder / "truth.json")


# ---------------------------------------------------------------------- CSV
def test_a_utf16_csv_is_named(tmp_path):
    path = tmp_path / "pairs.csv"
    path.write_text("xl,yl,xr,yr\n400,300,380,300\n", encoding="utf-16")
    refused(cli("triangulate", "--rig", SAMPLE / "rig.json", "--pairs", path, "--out", tmp_path / "o.csv")[0],
            path, "UTF-16", "UTF-8")
    path.write_bytes(b"xl,yl,xr,yr\n\xe9,300,380,300\n")  # Latin-1
    refused(cli("triangulate", "--rig", SAMPLE / "rig.json", "--pairs", path, "--out", tmp_path / "o.csv")[0],
            path, "not UTF-8 text")


# ---------------------------------------------------------------------- images
def png_header(width, height):
    """A PNG whose header says ``width`` x ``height`` (8-bit grey), with a few bytes of data."""
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))


def image_set(folder, left_bytes, suffix=".png"):
    """A one-pair set: ``left_bytes`` as left/0000<suffix>, a sample image on the right."""
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True)
    (folder / "left" / f"0000{suffix}").write_bytes(left_bytes)
    shutil.copy(SAMPLE / "bar" / "right" / "0000.png", folder / "right" / f"0000{suffix}")
    return folder


def test_an_image_over_the_pixel_limit_is_refused_from_its_header(data, tmp_path):
    folder = image_set(tmp_path / "big", png_header(40000, 40000))  # 1.6 Gpx: OpenCV's limit is 2**30
    out, _ = cli("calibrate", "--air", folder, "--water", folder, *HOUSING, "--out", tmp_path / "cal")
    refused(out, folder / "left" / "0000.png", "40000x40000", "megapixels")
    with pytest.raises(ImageSetError, match="megapixels"):
        read_stereo_set(folder)


def test_an_image_opencv_will_not_decode_is_an_image_set_error(tmp_path):
    """A BMP (no header read here: its size comes from decoding) over OpenCV's pixel limit raised
    cv2.error from decoding."""
    bmp = bytearray(cv2.imencode(".bmp", np.zeros((8, 8), np.uint8))[1].tobytes())
    struct.pack_into("<ii", bmp, 18, 40000, 40000)
    (tmp_path / "big.bmp").write_bytes(bytes(bmp))
    with pytest.raises(ImageSetError, match="big.bmp"):
        load_grey(tmp_path / "big.bmp")
    folder = image_set(tmp_path / "set", bytes(bmp), ".bmp")
    with pytest.raises(ImageSetError, match="left/0000.bmp"):
        read_stereo_set(folder)


@pytest.mark.parametrize("length", [20, 23])
def test_a_png_cut_short_in_its_header_is_an_unreadable_image(data, tmp_path, length):
    cut = (SAMPLE / "bar" / "left" / "0000.png").read_bytes()[:length]
    folder = image_set(tmp_path / "cut", cut)
    out, _ = cli("correct", "--rig", data / "rig800.json", "--set", folder, "--out", tmp_path / "out")
    refused(out, folder, "left/0000.png", "not readable")


# ---------------------------------------------------------------------- rig metadata and sizes
@pytest.mark.parametrize("names", [["rig.foo", "n_water"], ["left.bogus", "n_water"], ["rig.", "n_water"],
                                   [7, "n_water"], ["n_water", "middle.fx"]])
def test_an_unknown_covariance_parameter_is_named(tmp_path, names):
    bad = next(n for n in names if n != "n_water")

    def change(d):
        d["metadata"]["parameter_covariance"] = {"names": names, "matrix": [[1e-6, 0.0], [0.0, 1e-8]]}
    path = rig_file(tmp_path / "rig.json", change)
    (tmp_path / "pairs.csv").write_text("xl,yl,xr,yr\n800,600,760,600\n")
    out, _ = cli("triangulate", "--rig", path, "--pairs", tmp_path / "pairs.csv", "--out", tmp_path / "o.csv")
    refused(out, "metadata.parameter_covariance", repr(bad))
    with pytest.raises(RigFileError, match="unknown parameter name"):
        calibration_covariance(StereoRig.load_json(path))


def test_a_huge_integer_in_the_covariance_is_a_rig_file_error(tmp_path):
    path = rig_file(tmp_path / "rig.json", lambda d: d["metadata"].__setitem__(
        "parameter_covariance", {"names": ["n_water"], "matrix": [[HUGE]]}))
    with pytest.raises(RigFileError, match="parameter_covariance"):
        calibration_covariance(StereoRig.load_json(path))


@pytest.mark.parametrize("side, size", [("left", [1_000_000, 1_000_000]), ("right", [HUGE, 600]),
                                        ("right", [20000, 20000])])
def test_an_absurd_image_size_in_a_rig_is_refused_before_allocating(tmp_path, side, size):
    path = rig_file(tmp_path / "rig.json", lambda d: d[side].__setitem__("image_size_px", size))
    out, _ = cli("refraction-table", path)  # was a MemoryError (74.5 GiB) or a hang
    refused(out, path, f"{side}.image_size", "megapixels")
    with pytest.raises(CameraModelError, match="megapixels"):
        PinholeCamera(K=np.eye(3), image_size=tuple(size))
    PinholeCamera(K=np.eye(3), image_size=(14204, 10652))  # a 151-megapixel camera is fine


# ---------------------------------------------------------------------- messages that name the cause
def test_a_looping_or_dangling_link_is_named_as_such(data, tmp_path):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    out, _ = cli("correct", "--rig", data / "rig800.json", "--set", loop, "--range", "0.5", "3",
                 "--out", tmp_path / "o")
    refused(out, loop, "symbolic link that loops")
    (tmp_path / "photo.png").write_bytes(b"")
    out, _ = cli("correct", "--rig", data / "rig800.json", "--set", tmp_path / "photo.png", "--range", "0.5", "3",
                 "--out", tmp_path / "o")
    refused(out, "is a file, not a folder of images")


def test_a_bad_rig_in_truth_json_names_truth_json(tmp_path):
    project = tmp_path / "p"
    shutil.copytree(SAMPLE, project, ignore=shutil.ignore_patterns("*.png"))
    for name in ("air", "water", "bar", "specimens"):  # the images are not needed: it stops before them
        shutil.rmtree(project / name)
        (project / name).symlink_to(SAMPLE / name)
    truth = json.loads((project / "truth.json").read_text())
    truth["rig"]["left"]["K"] = [[1, 0], [0, 1]]
    (project / "truth.json").write_text(json.dumps(truth))
    out, seconds = cli("run", project, "--out", tmp_path / "run")
    refused(out, project / "truth.json", "rig:")
    assert seconds < 10 and not (tmp_path / "run").exists()
