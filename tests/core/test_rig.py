"""StereoRig: exact JSON round trip, field-naming errors, OpenCV YAML, atomic no-overwrite writes."""

import json

import cv2
import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon import RigFileError, StereoRig
from uw_stereo_addon.io.files import OutputExistsError

SAMPLE = REPO / "sample_projects" / "flat_port_pair" / "rig.json"


@pytest.fixture
def rig():
    return StereoRig.load_json(SAMPLE)


def test_json_round_trip_is_exact(rig, tmp_path, rng):
    # awkward floats survive exactly
    rig2 = StereoRig(left=rig.left, right=rig.right, R=rig.R, T=rig.T + rng.normal(0, 1e-3, 3) / 3,
                     metadata={"note": "x"})
    path = rig2.save_json(tmp_path / "rig.json")
    back = StereoRig.load_json(path)
    assert back.equals(rig2)
    assert back.left.port.normal.tolist() == rig2.left.port.normal.tolist()
    assert back.to_dict() == rig2.to_dict()


def test_transforms(rig):
    X = np.array([[0.1, -0.2, 2.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(rig.left_from_right(rig.right_from_left(X)), X, atol=1e-15)
    np.testing.assert_allclose(rig.right_from_left(np.zeros(3)), rig.T)
    assert rig.baseline_m == pytest.approx(0.25)


def test_save_refuses_to_overwrite(rig, tmp_path):
    path = rig.save_json(tmp_path / "rig.json")
    before = path.read_bytes()
    with pytest.raises(OutputExistsError, match="already exists"):
        rig.save_json(path)
    assert path.read_bytes() == before
    rig.save_json(path, overwrite=True)
    assert [p.name for p in tmp_path.iterdir()] == ["rig.json"]  # no temporary files left


def test_failed_write_leaves_target_untouched(rig, tmp_path):
    bad = StereoRig(left=rig.left, right=rig.right, metadata={"x": float("nan")})
    path = tmp_path / "rig.json"
    path.write_text("precious")
    with pytest.raises(ValueError):
        bad.save_json(path, overwrite=True)
    assert path.read_text() == "precious"
    assert [p.name for p in tmp_path.iterdir()] == ["rig.json"]


def _mutated(mutate):
    data = json.loads(SAMPLE.read_text())
    mutate(data)
    return data


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.pop("schema_version"), "schema_version: missing field"),
    (lambda d: d.update(schema_version=99), "schema_version: .* reads rig files of schema_version 1 or 2"),
    (lambda d: d.update(kind="something.else"), "kind: expected"),
    (lambda d: d.pop("left"), "left: missing field"),
    (lambda d: d["left"].pop("K"), "left.K: missing field"),
    (lambda d: d["right"]["K"].pop(), r"right.K: expected shape \(3, 3\)"),
    (lambda d: d["left"].update(image_size_px=[1600]), "left.image_size_px"),
    (lambda d: d["left"]["distortion"].update(model="fisheye"), "left.distortion.model"),
    (lambda d: d["left"]["distortion"].update(coefficients=[0, "a", 0, 0]), r"left.distortion.coefficients\[1\]"),
    (lambda d: d["left"]["port"].pop("n_water"), "left.port.n_water: missing field"),
    (lambda d: d["right"]["port"].update(n_glass=0.5), "right.port.n_glass: a refractive index"),
    (lambda d: d["right"]["port"].update(normal=[0, 0, 2]), "right.port.normal: must be a unit vector"),
    (lambda d: d["right"]["port"].update(interface_distance_m=-0.01), "right.port.interface_distance_m"),
    (lambda d: d["right"]["port"].update(type="dome"), "right.port.type"),
    (lambda d: d["left"]["K"][0].__setitem__(0, -5.0), "left.K: focal lengths must be positive"),
    (lambda d: d["right_from_left"].pop("T_m"), "right_from_left.T_m: missing field"),
    (lambda d: d["right_from_left"].update(R=[[1, 0, 0], [0, 1, 0], [0, 0, 2]]), "right_from_left.R: not a rotation"),
])
def test_bad_rig_files_name_the_field(mutate, match, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_mutated(mutate)))
    with pytest.raises(RigFileError, match=match):
        StereoRig.load_json(path)


def test_unreadable_files(tmp_path):
    with pytest.raises(RigFileError, match="cannot read"):
        StereoRig.load_json(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(RigFileError, match="not valid JSON"):
        StereoRig.load_json(tmp_path / "bad.json")
    (tmp_path / "nan.json").write_text(SAMPLE.read_text().replace('"n_air": 1.0', '"n_air": NaN', 1))
    with pytest.raises(RigFileError, match="must be finite"):
        StereoRig.load_json(tmp_path / "nan.json")


def test_opencv_yaml_reads_back(rig, tmp_path):
    path = rig.export_opencv_yaml(tmp_path / "stereo.yaml")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    np.testing.assert_array_equal(fs.getNode("K1").mat(), rig.left.pinhole.K)
    np.testing.assert_array_equal(fs.getNode("K2").mat(), rig.right.pinhole.K)
    np.testing.assert_array_equal(fs.getNode("D1").mat().ravel(), rig.left.pinhole.dist)
    np.testing.assert_array_equal(fs.getNode("R").mat(), rig.R)
    np.testing.assert_array_equal(fs.getNode("T").mat().ravel(), rig.T)
    assert fs.getNode("image_size1").mat().ravel().tolist() == [1600, 1200]
    assert fs.getNode("port2_interface_distance_m").real() == rig.right.port.interface_distance_m
    fs.release()
    with pytest.raises(OutputExistsError):
        rig.export_opencv_yaml(path)


def test_opencv_yaml_on_a_full_disk_is_an_error_and_keeps_the_old_file(rig, tmp_path, monkeypatch):
    """cv2.FileStorage reports no write errors: a disk that takes nothing leaves an empty file. The
    export reads its file back, refuses it, and the YAML it was to replace stays as it was."""
    path = rig.export_opencv_yaml(tmp_path / "stereo.yaml")
    good = path.read_bytes()
    real = cv2.FileStorage

    class FullDisk:
        def __init__(self, name, flags):
            self.fs, self.name, self.writing = real(name, flags), name, bool(flags & cv2.FILE_STORAGE_WRITE)

        def __getattr__(self, attr):
            return getattr(self.fs, attr)

        def release(self):
            self.fs.release()
            if self.writing:
                open(self.name, "w").close()  # what a full disk keeps of it

    monkeypatch.setattr(cv2, "FileStorage", FullDisk)
    with pytest.raises(RigFileError, match="could not write it completely"):
        rig.export_opencv_yaml(path, overwrite=True)
    assert path.read_bytes() == good and [p.name for p in tmp_path.iterdir()] == ["stereo.yaml"]


@pytest.mark.parametrize("project", ["flat_port_pair", "dome_port_pair"])
def test_sample_rig_is_regenerable(project):
    """sample_projects/<project>/rig.json is exactly what its script writes, and the rig its renders
    were made from (truth.json, at half size)."""
    import importlib.util

    folder = SAMPLE.parents[1] / project
    spec = importlib.util.spec_from_file_location(f"make_rig_{project}", folder / "make_rig.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rig = mod.make_rig()
    assert rig.equals(StereoRig.load_json(folder / "rig.json"))
    rendered = StereoRig.from_dict(json.loads((folder / "truth.json").read_text())["rig"])
    assert rendered.left.port.equals(rig.left.port) and rendered.right.port.equals(rig.right.port)


def test_more_bad_files(tmp_path, rig):
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(RigFileError, match="not a text"):
        StereoRig.load_json(tmp_path / "binary.json")
    data = json.loads(SAMPLE.read_text())
    data["schema_version"] = True
    (tmp_path / "bool.json").write_text(json.dumps(data))
    with pytest.raises(RigFileError, match="schema_version"):
        StereoRig.load_json(tmp_path / "bool.json")


def test_written_files_have_ordinary_permissions_and_clear_write_errors(rig, tmp_path):
    import os
    import stat

    from uw_stereo_addon import UWStereoError

    path = rig.save_json(tmp_path / "rig.json")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    with pytest.raises(UWStereoError, match="does not exist"):
        rig.save_json(tmp_path / "missing" / "rig.json")
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(UWStereoError, match="cannot write"):
        rig.save_json(tmp_path / "dir.json", overwrite=True)


@pytest.mark.parametrize("housing", ["thick_far", "dome", "tank"])
def test_with_housings_changes_the_housing_and_nothing_else(housing):
    import dataclasses

    from uw_stereo_addon.geometry.examples import example_rig

    rig = example_rig(housing)
    thicker = rig.with_housings(lambda part: dataclasses.replace(part, glass_thickness_m=part.glass_thickness_m + 1e-3))
    for before, after in ((rig.left, thicker.left), (rig.right, thicker.right)):
        assert after.pinhole.equals(before.pinhole)
        assert after.port.glass_thickness_m == pytest.approx(before.port.glass_thickness_m + 1e-3, abs=1e-15)
        assert after.port.kind == before.port.kind
        assert np.allclose(after.port.free_values(), before.port.free_values(), atol=1e-15)
    assert np.array_equal(thicker.R, rig.R) and np.array_equal(thicker.T, rig.T)
    assert (thicker.interface is None) == (rig.interface is None)
    dry = rig.in_air()
    assert dry.left.port.n_water == 1.0 and dry.right.port.n_water == 1.0
    bare = rig.in_air(with_housings=False)
    assert bare.left.port is None and bare.right.port is None and bare.interface is None
