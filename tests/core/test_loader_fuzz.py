"""A seeded fuzz of the core's file loaders (scripts/fuzz_loaders.py, which runs many more cases):
each mutated seed file must load as a sane object or raise a UWStereoError with a message, never
another exception, never hang. A failure names the loader, the seed and case index and shows the
input (shortened); ``scripts/fuzz_loaders.py --loader NAME --seed S --first CASE --cases 1`` reruns it."""

import importlib.util
import sys

import pytest
from conftest import REPO

_spec = importlib.util.spec_from_file_location("fuzz_loaders", REPO / "scripts" / "fuzz_loaders.py")
fuzz_loaders = sys.modules["fuzz_loaders"] = importlib.util.module_from_spec(_spec)  # dataclasses look it up
_spec.loader.exec_module(fuzz_loaders)

SEED = 20
#: cases per loader (about 3000 in all); the images decode, so they get fewer
CASES = {name: 150 if name.startswith("image") else 270 for name in fuzz_loaders.LOADERS}


@pytest.mark.parametrize("name", list(fuzz_loaders.LOADERS))
def test_a_mutated_file_loads_or_raises_a_project_error(tmp_path, name):
    outcomes = list(fuzz_loaders.fuzz(fuzz_loaders.LOADERS[name], tmp_path, CASES[name], SEED))
    failures = [o for o in outcomes if o.status == "failure"]
    assert not failures, f"{len(failures)} of {len(outcomes)} cases failed:\n" + "\n".join(
        o.describe() for o in failures[:5])
    assert sum(o.status == "project error" for o in outcomes) > 0  # the mutations do reach the checks


def test_the_seeds_load(tmp_path):
    """Unmutated, every seed loads and passes the sanity check (the fuzz starts from valid files)."""
    for name, loader in fuzz_loaders.LOADERS.items():
        work = tmp_path / name
        work.mkdir()
        for k, data in enumerate(loader.prepare(work)):
            out = fuzz_loaders.run_case(loader, work, data, -1, k)
            assert out.status == "loaded", out.describe()


# ---------------------------------------------------------------------- what the fuzzer found (each once, by hand)
def test_the_bugs_the_fuzzer_found_are_project_errors(tmp_path):
    import numpy as np

    from uw_stereo_addon import (
        DatasetError,
        DesignError,
        DetectionError,
        ImageSetError,
        PlyError,
        ProjectError,
        RigDesign,
        RigFileError,
        StereoRig,
        load_grey,
        load_project,
        read_clicks,
        read_dataset,
        read_detections,
        read_ply,
    )
    from uw_stereo_addon.project.config import read_truth

    deep = "[" * 100_000 + "]" * 100_000
    cases = [(RigFileError, "nested too deeply", lambda p: StereoRig.load_json(p), "rig.json", deep),
             (ProjectError, "nested too deeply", lambda p: load_project(p.parent), "project.json", deep),
             (ProjectError, "nested too deeply", read_truth, "truth.json", deep),
             (DetectionError, "nested too deeply", read_detections, "d.json", deep),
             (DesignError, "nested too deeply", RigDesign.load_json, "design.json", deep),
             (ProjectError, "field limit", lambda p: read_clicks(p, {}), "clicks.csv", "set\n\"" + "1" * 140_000),
             (DetectionError, "annotation 1: expected an object", read_detections, "d.json",
              '{"images": [{"id": 1, "file_name": "a.png"}], "annotations": ["x"]}'),
             (DetectionError, "not a COCO file", read_detections, "d.json",
              '{"images": [{"id": 1, "file_name": "a.png"}], "annotations": [{"image_id": 1, "score": 1' + "0" * 400
              + "}]}"),
             (DetectionError, "score must be a finite number", read_detections, "d.csv",
              "image,category,score,x1,y1,x2,y2\na.png,fish,1e999,1,2,3,4\n"),
             (DetectionError, "line 2: 1 cells", read_detections, "d.csv", "image,category,x1,y1\na.png\n")]
    for error, match, load, name, text in cases:
        (tmp_path / name).write_text(text)
        with pytest.raises(error, match=match):
            load(tmp_path / name)
    design = {**fuzz_loaders.DESIGN, "image_size_px": [10 ** 400, 1080]}
    with pytest.raises(DesignError, match="megapixels"):
        RigDesign.from_dict(design)
    with pytest.raises(DesignError, match="beyond the floats"):
        RigDesign.from_dict({**fuzz_loaders.DESIGN, "focal_length_mm": 1e308})
    dataset = tmp_path / "m.csv"
    dataset.write_bytes(fuzz_loaders._dataset_seeds(tmp_path)[0])
    header, first = dataset.read_text().splitlines()[:2]
    cells = first.split(",")
    cells[header.split(",").index("value_mm")] = "1e999"
    dataset.write_text(header + "\n" + ",".join(cells) + "\n")
    with pytest.raises(DatasetError, match="line 2: column value_mm: expected a finite number"):
        read_dataset(dataset)
    ply = fuzz_loaders._ply_seeds(tmp_path)[0]
    (tmp_path / "lie.ply").write_bytes(ply.replace(b"element vertex 5", b"element vertex -8").replace(
        b"element face 3", b"element face 18"))  # 15 * -8 + 13 * 18 bytes: the size it has
    with pytest.raises(PlyError, match="not a uw-stereo PLY"):
        read_ply(tmp_path / "lie.ply")
    end = ply.index(b"end_header\n") + len(b"end_header\n")
    (tmp_path / "nan.ply").write_bytes(ply[:end] + np.float32(np.nan).tobytes() + ply[end + 4:])
    with pytest.raises(PlyError, match="vertex 0 holds NaN"):
        read_ply(tmp_path / "nan.ply")
    png = bytearray(fuzz_loaders._image_seeds(tmp_path)[0])
    png[33:37] = (0xFC000050).to_bytes(4, "big")  # the first chunk after IHDR claims 4 GB
    (tmp_path / "claims.png").write_bytes(bytes(png))
    with pytest.raises(ImageSetError, match="claims 4227858512 bytes"):
        load_grey(tmp_path / "claims.png")
