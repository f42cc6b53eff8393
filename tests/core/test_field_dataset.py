"""The field dataset (measurement.dataset), detections as seeds (measurement.detections,
project.seeds) and the quality rules of project.json: round trips through the CSV and the CLI,
each quality rule, the fish-measurement layout, the detection readers and their errors, and the
acceptance on the sample: the detections of the bar set reach the lengths the clicks reach.

Units: values mm, points m (left camera's OpenCV frame), pixels of the ORIGINAL images."""

import copy
import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from uw_stereo_addon.errors import UWStereoError
from uw_stereo_addon.geometry.rig import StereoRig
from uw_stereo_addon.measurement.dataset import (
    COLUMNS,
    FISH_COLUMNS,
    DatasetError,
    QualityRules,
    Record,
    dataset_columns,
    frame_number,
    read_dataset,
    write_dataset,
    write_fish_table,
)
from uw_stereo_addon.measurement.detections import DetectionError, read_detections
from uw_stereo_addon.project.clicks import read_clicks
from uw_stereo_addon.project.config import DEFAULT_PIXEL_SIGMA_PX, ProjectError, load_project
from uw_stereo_addon.project.results import measure_clicks
from uw_stereo_addon.project.seeds import clicked_from_detections

SAMPLE = REPO / "sample_projects" / "flat_port_pair"
TRUE_BAR_MM = 500.0
NAN = float("nan")


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


# ---------------------------------------------------------------- records and the CSV round trip

def make_records():
    """One record of each kind, with awkward text, NaN fields and frame names."""
    return [
        Record(label='bar, "the long one"', kind="length", value_mm=500.123456789,
               points_m=[[0.1, -0.05, 1.2], [0.4, 0.1, 1.3], [0.55, 0.12, 1.31]],
               pixels=[[277.37, 368.38, 237.02, 364.2], [300.5, 380.25, 260.0, 370.0], [407.18, 429.96, 372.08, 425.28]],
               sigma_mm=0.8, sigma_pixels_mm=0.5, sigma_calibration_mm=NAN, gap_mm=0.2, reprojection_px=0.05,
               uid="a1", set="dive 1", pair="frame_000125.png", left_image="/data/left/frame_000125.png",
               right_image="/data/right/frame_000125.png", time_s=5.0, species="Pagrus auratus",
               comment="tail bent, measured to the fork", source="clicks"),
        Record(label="growth 3", kind="height", value_mm=25.5, points_m=[[0.0, 0.0, 1.0], [0.0, 0.02, 1.0]],
               sigma_mm=0.3, set="reef", pair="0007.png", species="Æsculapius ‘Ünïcode’ 鱼",
               comment='line 1\nline 2, with "quotes"', warnings="far; fuzzy"),
        Record(label="substrate", kind="plane", value_mm=1.25,
               points_m=[[-0.1, -0.1, 2.0], [0.1, -0.1, 2.0], [0.1, 0.1, 2.0], [-0.1, 0.1, 2.0]],
               pair="frame_000007.png", left_image="frame_000007.png"),
        Record(label="urchin", kind="count", value_mm=NAN, points_m=[[0.3, 0.2, 6.0]], number=12, species="",
               comment="", gap_mm=7.5, pair="img.png"),
    ]


def test_frames_come_from_the_names():
    assert frame_number("frame_000125.png") == 125 and frame_number("/x/frame_7.jpg") == 7
    assert frame_number("0000.png") == -1 and frame_number("") == -1
    r = make_records()
    assert [x.frame for x in r] == [125, -1, 7, -1]
    assert r[3].range_m == pytest.approx(math.sqrt(0.3**2 + 0.2**2 + 36.0))  # computed when not given


def test_dataset_round_trip_is_lossless(tmp_path):
    records = make_records()
    a = write_dataset(tmp_path / "a.csv", records)
    header, rows = read_csv(a)
    assert tuple(header) == COLUMNS and len(rows) == 4
    back = read_dataset(a)
    b = write_dataset(tmp_path / "b.csv", back)
    assert a.read_bytes() == b.read_bytes()
    for r, s in zip(records, back):
        for c in ("uid", "label", "kind", "set", "pair", "left_image", "right_image", "frame", "number", "species",
                  "comment", "source", "warnings"):
            assert getattr(s, c) == getattr(r, c), c
        for c in ("value_mm", "sigma_mm", "sigma_pixels_mm", "sigma_calibration_mm", "range_m", "gap_mm",
                  "reprojection_px", "time_s", "direction_deg", "obliquity_deg"):
            x, y = getattr(r, c), getattr(s, c)
            assert (math.isnan(x) and math.isnan(y)) or x == pytest.approx(y, rel=1e-8, abs=1e-9), c
        np.testing.assert_allclose(s.points_m, r.points_m, atol=1e-9)
        np.testing.assert_allclose(s.pixels, r.pixels, atol=1e-4)
    assert back[1].species == "Æsculapius ‘Ünïcode’ 鱼" and back[1].comment == 'line 1\nline 2, with "quotes"'
    assert back[0].label == 'bar, "the long one"' and math.isnan(back[0].sigma_calibration_mm)
    assert back[3].pixels.shape == (0, 4) and back[3].number == 12


def test_derived_columns_are_recomputed_on_reading(tmp_path):
    records = make_records()
    a = write_dataset(tmp_path / "a.csv", records)
    header, rows = read_csv(a)
    q, obl = header.index("quality"), header.index("obliquity_deg")
    failing = [k for k, row in enumerate(rows) if row[q] != "pass"]
    assert failing == [3] and "range 6.01 m > 5 m" in rows[3][q] and "ray gap 7.50 mm > 5 mm" in rows[3][q]
    edited = [row[:] for row in rows]
    edited[3][q] = "pass"
    edited[2][obl] = "45"  # a stale obliquity, by hand
    with open(tmp_path / "edited.csv", "w", newline="", encoding="utf-8") as f:
        csv.writer(f, lineterminator="\n").writerows([header] + edited)
    back = read_dataset(tmp_path / "edited.csv")
    b = write_dataset(tmp_path / "b.csv", back)
    assert read_csv(b)[1][3][q] == rows[3][q] and a.read_bytes() == b.read_bytes()
    # other rules, other verdicts: the file follows the rules it is written with
    loose = write_dataset(tmp_path / "c.csv", back, QualityRules(max_range_m=0, max_gap_mm=0))
    assert read_csv(loose)[1][3][q] == "pass"


def test_dataset_errors(tmp_path):
    a = write_dataset(tmp_path / "a.csv", make_records())
    header, rows = read_csv(a)
    with open(tmp_path / "short.csv", "w", newline="") as f:
        csv.writer(f).writerows([[h for h in header if h != "gap_mm"]])
    with pytest.raises(DatasetError, match="no column gap_mm"):
        read_dataset(tmp_path / "short.csv")
    rows[0][header.index("kind")] = "area"
    with open(tmp_path / "kind.csv", "w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows([header] + rows)
    with pytest.raises(DatasetError, match="line 2: .*kind must be one of"):
        read_dataset(tmp_path / "kind.csv")
    with pytest.raises(DatasetError, match="finite 3-D points"):
        Record(label="x", kind="length", value_mm=1.0, points_m=[[0, 0, NAN]])


def test_cli_detections_round_trip(tmp_path):
    """`measure --detections` writes the dataset; read_dataset + write_dataset give it back column by column."""
    rig_file = StereoRig.from_dict(json.loads((SAMPLE / "truth.json").read_text())["rig"]).save_json(
        tmp_path / "rig.json")
    out, fish = tmp_path / "a.csv", tmp_path / "fish.csv"
    cmd = [sys.executable, "-m", "uw_stereo_addon", "measure", "--rig", str(rig_file), "--detections",
           str(SAMPLE / "detections.json"), "--sets", f"bar={SAMPLE / 'bar'}", "--refine", "corner",
           "--out", str(out), "--fish-table", str(fish)]
    r = subprocess.run(cmd, check=False, cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    header, rows = read_csv(out)
    assert tuple(header) == COLUMNS and len(rows) == 6  # no truth columns: none given
    again = write_dataset(tmp_path / "b.csv", read_dataset(out))
    col = {h: [row[k] for row in rows] for k, h in enumerate(header)}
    col2 = dict(zip(*read_csv(again)[:1], zip(*read_csv(again)[1])))
    for h in COLUMNS:
        assert list(col2[h]) == col[h], h
    assert again.read_bytes() == out.read_bytes()
    assert set(col["source"]) == {"detections"} and set(col["set"]) == {"bar"}
    assert all(abs(float(v) - TRUE_BAR_MM) < 1.0 for v in col["value_mm"])
    fh, frows = read_csv(fish)
    assert tuple(fh) == FISH_COLUMNS and len(frows) == 6


def test_dataset_of_measured_points_rewrites_byte_identical(tmp_path, rng):
    records = [Record(label=f"x{k}", kind="length", value_mm=500.0, points_m=rng.uniform([-1, -1, 1], [1, 1, 3], (2, 3)))
               for k in range(50)]
    a = write_dataset(tmp_path / "a.csv", records)
    assert a.read_bytes() == write_dataset(tmp_path / "b.csv", read_dataset(a)).read_bytes()


# ---------------------------------------------------------------- quality rules and geometry

def rec(kind="length", points=((0.0, 0.0, 1.0), (0.1, 0.0, 1.0)), **kw):
    return Record(label="t", kind=kind, value_mm=kw.pop("value_mm", 100.0), points_m=points, **kw)


@pytest.mark.parametrize("rule, under, over, word", [
    ("max_sigma_pct", {"sigma_mm": 1.9}, {"sigma_mm": 2.1}, "sigma 2.10 %"),
    ("max_range_m", {"range_m": 4.9}, {"range_m": 5.1}, "range 5.10 m"),
    ("max_gap_mm", {"gap_mm": 4.9}, {"gap_mm": 5.1}, "ray gap 5.10 mm"),
    ("max_reprojection_px", {"reprojection_px": 0.9}, {"reprojection_px": 1.1}, "reprojection 1.10 px"),
    ("max_obliquity_deg", {"points": ((0.0, 0.0, 1.0), (0.1, 0.0, 1.0 + 0.1 * math.tan(math.radians(55))))},
     {"points": ((0.0, 0.0, 1.0), (0.1, 0.0, 1.0 + 0.1 * math.tan(math.radians(70))))}, "obliquity"),
])
def test_each_quality_rule(rule, under, over, word):
    rules = QualityRules()
    assert rules.failures(rec(**under)) == []
    fails = rules.failures(rec(**over))
    assert len(fails) == 1 and word in fails[0]
    assert QualityRules(**{rule: 0}).failures(rec(**over)) == []  # 0: off


def test_sigma_share_is_for_lengths_only():
    assert QualityRules().failures(rec("height", value_mm=20.0, sigma_mm=10.0)) == []
    assert QualityRules().failures(rec("length", value_mm=20.0, sigma_mm=10.0)) == ["sigma 50.00 % > 2 %"]
    assert QualityRules().failures(rec("length", value_mm=20.0)) == []  # unknown sigma passes


@pytest.mark.parametrize("bad", [-1.0, NAN, "2", None, float("inf")])
def test_bad_thresholds_are_refused(bad):
    for name in ("max_sigma_pct", "max_range_m", "max_gap_mm", "max_obliquity_deg", "max_reprojection_px"):
        with pytest.raises(DatasetError, match=name):
            QualityRules(**{name: bad})


def test_direction_and_obliquity():
    ahead = rec("count", points=[(0.0, 0.0, 2.0)])
    assert ahead.direction_deg == pytest.approx(0.0, abs=1e-9) and math.isnan(ahead.obliquity_deg)
    assert rec("count", points=[(1.0, 0.0, 1.0)]).direction_deg == pytest.approx(45.0)
    assert rec("count", points=[(0.0, -1.5, 1.5)]).direction_deg == pytest.approx(45.0)
    across = rec(points=[(-0.1, 0.0, 1.0), (0.1, 0.0, 1.0)])
    assert across.obliquity_deg == pytest.approx(0.0, abs=1e-6) and across.direction_deg == pytest.approx(0.0)
    along = rec(points=[(0.5, 0.0, 0.5), (0.7, 0.0, 0.7)])  # on the line of sight, 45 deg off axis
    assert along.obliquity_deg == pytest.approx(90.0) and along.direction_deg == pytest.approx(45.0)
    height = rec("height", points=[(0.0, 0.0, 1.0), (0.0, 0.0, 1.1)])
    assert height.obliquity_deg == pytest.approx(90.0)
    facing = rec("plane", points=[(-0.1, -0.1, 2.0), (0.1, -0.1, 2.0), (0.1, 0.1, 2.0), (-0.1, 0.1, 2.0)])
    assert facing.obliquity_deg == pytest.approx(0.0, abs=1e-6)
    edge_on = rec("plane", points=[(0.0, -0.1, 1.9), (0.0, 0.1, 1.9), (0.0, 0.1, 2.1), (0.0, -0.1, 2.1)])
    assert edge_on.obliquity_deg == pytest.approx(90.0)


# ---------------------------------------------------------------- the fish-measurement layout

def test_fish_table(tmp_path):
    records = make_records()
    path, left_out = write_fish_table(tmp_path / "fish.csv", records)
    assert left_out == 2  # the height and the plane
    header, rows = read_csv(path)
    assert tuple(header) == FISH_COLUMNS and len(rows) == 2
    length, count = (dict(zip(header, row)) for row in rows)
    assert length["Genus"] == "Pagrus" and length["Species"] == "auratus" and length["Family"] == ""
    assert float(length["Length (mm)"]) == pytest.approx(500.123456789, rel=1e-8)
    assert float(length["Precision (mm)"]) == pytest.approx(0.8) and float(length["RMS (mm)"]) == pytest.approx(0.2)
    assert length["Frame"] == "125" and float(length["Time (mins)"]) == pytest.approx(5.0 / 60)
    assert length["Filename"] == "frame_000125.png" and length["OpCode"] == "dive 1"
    mid = np.mean([[0.1, -0.05, 1.2], [0.4, 0.1, 1.3], [0.55, 0.12, 1.31]], axis=0) * 1e3
    assert [float(length[f"Mid{a} (mm)"]) for a in "XYZ"] == pytest.approx(list(mid))
    assert float(length["Range (mm)"]) == pytest.approx(records[0].range_m * 1e3)
    assert float(length["Direction (deg)"]) == pytest.approx(records[0].direction_deg)
    assert length["Comment"] == 'bar, "the long one"; tail bent, measured to the fork'
    # the count: no length, NaN as blank, its number kept
    assert count["Length (mm)"] == "" and count["Precision (mm)"] == "" and count["Time (mins)"] == ""
    assert count["Frame"] == "" and count["Number"] == "12" and count["Genus"] == "" and count["Species"] == ""
    assert float(count["Range (mm)"]) == pytest.approx(records[3].range_m * 1e3)
    assert "nan" not in path.read_text().lower()


def test_fish_table_edge_cases(tmp_path):
    from uw_stereo_addon.io.files import OutputExistsError

    records = [rec(species="Pagrus auratus major", pair="0042.png", frame=0, time_s=0.0, sigma_mm=0.5),
               rec("count", value_mm=7.0, species="Sparidae", number=3, comment="school")]
    path, left_out = write_fish_table(tmp_path / "fish.csv", records)
    assert left_out == 0
    header, rows = read_csv(path)
    first, count = (dict(zip(header, row)) for row in rows)
    assert (first["Genus"], first["Species"]) == ("Pagrus", "auratus major")
    assert first["Filename"] == "0042.png"  # no image path: the pair's name
    assert first["Frame"] == "0" and float(first["Time (mins)"]) == 0.0
    assert float(first["Length (mm)"]) == 100.0 and float(first["Precision (mm)"]) == 0.5
    assert count["Length (mm)"] == "" and count["Precision (mm)"] == ""  # a count has no length, whatever its value
    assert (count["Genus"], count["Species"], count["Number"], count["Comment"]) == ("Sparidae", "", "3", "t; school")
    with pytest.raises(OutputExistsError):
        write_fish_table(path, records)
    assert write_fish_table(path, records[:1], overwrite=True)[0] == path and len(read_csv(path)[1]) == 1


# ---------------------------------------------------------------- detections

def coco(tmp_path, annotations, images=None, name="d.json"):
    doc = {"images": images if images is not None else [{"id": 1, "file_name": "left/0000.png"}],
           "annotations": annotations,
           "categories": [{"id": 3, "name": "fish", "keypoints": ["snout", "fork"]}]}
    (tmp_path / name).write_text(json.dumps(doc))
    return tmp_path / name


def test_coco_keypoints_and_boxes(tmp_path):
    path = coco(tmp_path, [
        {"image_id": 1, "category_id": 3, "keypoints": [10, 20, 2, 30, 40, 0, 50, 60, 1], "score": 0.8},
        {"image_id": 1, "category_id": 3, "bbox": [100, 200, 80, 20]},
        {"image_id": 1, "category_id": 3, "bbox": [100, 200, 10, 40]},
    ])
    kp, wide, tall = read_detections(path)
    assert kp.image == "left/0000.png" and kp.category == "fish" and kp.score == 0.8
    assert kp.keypoint_names == ("snout", "fork")
    assert np.isnan(kp.keypoints[1]).all() and kp.keypoints[[0, 2]].tolist() == [[10, 20], [50, 60]]
    assert kp.seed_points.tolist() == [[10, 20], [50, 60]]
    assert wide.box == (100, 200, 80, 20) and wide.seed_points.tolist() == [[100, 210], [180, 210]]
    assert tall.seed_points.tolist() == [[105, 200], [105, 240]]
    shifted = read_detections(path, pixel_origin="corner")
    assert shifted[0].keypoints[0].tolist() == [9.5, 19.5] and shifted[1].box == (99.5, 199.5, 80, 20)


def test_csv_keypoints_and_boxes(tmp_path):
    (tmp_path / "k.csv").write_text("image,category,score,x1,y1,x2,y2\nleft/0000.png,fish,0.9,1,2,3,4\n"
                                    "left/0001.png,bar,,5,6,,\n")
    a, b = read_detections(tmp_path / "k.csv")
    assert a.keypoints.tolist() == [[1, 2], [3, 4]] and a.score == 0.9 and math.isnan(b.score)
    assert b.category == "bar" and np.isnan(b.keypoints[1]).all()
    with pytest.raises(DetectionError, match="fewer than 2 visible keypoints"):
        _ = b.seed_points
    (tmp_path / "b.csv").write_text("image,category,box_x,box_y,box_w,box_h\nleft/0000.png,fish,10,20,30,8\n")
    (d,) = read_detections(tmp_path / "b.csv")
    assert d.box == (10, 20, 30, 8) and d.seed_points.tolist() == [[10, 24], [40, 24]]
    (d,) = read_detections(tmp_path / "b.csv", pixel_origin="corner")
    assert d.seed_points.tolist() == [[9.5, 23.5], [39.5, 23.5]]


@pytest.mark.parametrize("name, text, word", [
    ("a.json", "{ not json", "not a COCO file: not valid JSON"),
    ("a.json", "", "not a COCO file: not valid JSON"),
    ("a.json", json.dumps({"annotations": []}), "no 'images'"),
    ("a.json", json.dumps({"images": [{"id": 1, "file_name": "x.png"}],
                           "annotations": [{"image_id": 2, "bbox": [0, 0, 1, 1]}]}), "image_id 2 is not in 'images'"),
    ("a.json", json.dumps({"images": [{"id": 1, "file_name": "x.png"}],
                           "annotations": [{"image_id": 1, "keypoints": [1, 2, 2, 3]}]}), "triples"),
    ("a.json", json.dumps({"images": [{"id": 1, "file_name": "x.png"}],
                           "annotations": [{"image_id": 1, "bbox": [0, 0, -5, 1]}]}), "width and height >= 0"),
    ("a.json", json.dumps({"images": [{"id": 1}], "annotations": []}), "not a COCO file"),
    ("a.json", json.dumps({"images": [], "annotations": []}), "no detections"),
    ("a.csv", "picture,kind,x1,y1\na.png,fish,1,2\n", "no column 'image'"),
    ("a.csv", "image,kind,x1,y1\na.png,fish,1,2\n", "no column 'category'"),
    ("a.csv", "image,category,score\na.png,fish,1\n", "neither keypoint columns"),
    ("a.csv", "image,category,x1,y1\na.png,fish,one,2\n", "line 2"),
    ("a.csv", "image,category,x1,y1\n", "no detections"),
    ("a.txt", "image,category,x1,y1\n", r"COCO JSON \(\.json\) or CSV \(\.csv\)"),
])
def test_malformed_detections_say_what_is_wrong(tmp_path, name, text, word):
    (tmp_path / name).write_text(text)
    with pytest.raises(DetectionError, match=word) as e:
        read_detections(tmp_path / name)
    assert isinstance(e.value, UWStereoError)


def test_empty_detections_csv_is_a_detection_error(tmp_path):
    (tmp_path / "a.csv").write_text("")
    with pytest.raises(DetectionError, match="empty"):
        read_detections(tmp_path / "a.csv")


def test_bad_pixel_origin(tmp_path):
    with pytest.raises(DetectionError, match="pixel_origin"):
        read_detections(coco(tmp_path, [{"image_id": 1, "bbox": [0, 0, 1, 1]}]), pixel_origin="top-left")


# ---------------------------------------------------------------- acceptance on the sample

@pytest.fixture(scope="module")
def sample():
    """The rendered rig, the bar set, the click-measured bar lengths (mm, by pair) and the detections."""
    rig_dict = json.loads((SAMPLE / "truth.json").read_text())["rig"]  # rig.json is for 1600x1200: not these images
    rig = StereoRig.from_dict(rig_dict)
    scenes = {"bar": SAMPLE / "bar"}
    clicked = [m for m in read_clicks(SAMPLE / "clicks.csv", {"bar": SAMPLE / "bar",
                                                              "specimens": SAMPLE / "specimens"}) if m.set == "bar"]
    clicks_mm = {r.clicked.pair: r.value_mm
                 for r in measure_clicks(rig, clicked, scenes, pixel_sigma=DEFAULT_PIXEL_SIGMA_PX)}
    truth = json.loads((SAMPLE / "truth.json").read_text())["measurements"]
    assert len(clicks_mm) == 6 and all(truth[f"bar ({p[:4]})"]["value_mm"] == TRUE_BAR_MM for p in clicks_mm)
    return rig_dict, rig, scenes, clicks_mm, read_detections(SAMPLE / "detections.json")


def seeded_mm(rig, detections, scenes, refine="corner"):
    clicked = clicked_from_detections(rig, detections, scenes, refine=refine)
    return {r.clicked.pair: r.value_mm for r in measure_clicks(rig, clicked, scenes,
                                                               pixel_sigma=DEFAULT_PIXEL_SIGMA_PX)}


def acceptance(values: dict, clicks_mm: dict) -> dict:
    """What the acceptance asks of the detection-seeded bar lengths (mm): each within 0.02 mm of the
    click-measured one, and their mean within 0.1 % of the true 500 mm."""
    return {"same as clicks": bool(set(values) == set(clicks_mm)
                                   and max(abs(values[p] - clicks_mm[p]) for p in clicks_mm) <= 0.02),
            "mean within 0.1 %": bool(abs(np.mean(list(values.values())) - TRUE_BAR_MM) / TRUE_BAR_MM * 100 <= 0.1)}


@pytest.mark.parametrize("which", ["both images", "left images only"])
def test_detections_reach_the_clicks(sample, which):
    _rig_dict, rig, scenes, clicks_mm, detections = sample
    if which == "left images only":  # no right detection: the right points searched along the whole curves
        detections = [d for d in detections if "/left/" in d.image]
        assert len(detections) == 6
    values = seeded_mm(rig, detections, scenes)
    assert acceptance(values, clicks_mm) == {"same as clicks": True, "mean within 0.1 %": True}, values
    assert max(abs(values[p] - clicks_mm[p]) for p in clicks_mm) < 0.01  # measured: 0.0068 mm
    assert abs(np.mean(list(values.values())) - TRUE_BAR_MM) < 0.1  # measured: 499.984 mm


def test_match_refine_keeps_the_detector_error(sample):
    """refine 'match' keeps the left points as detected (1.5 px noise): mm off the clicks' lengths."""
    _rig_dict, rig, scenes, clicks_mm, detections = sample
    values = seeded_mm(rig, detections, scenes, refine="match")
    worst = max(abs(values[p] - clicks_mm[p]) for p in clicks_mm)
    assert 0.3 < worst < 10.0 and not acceptance(values, clicks_mm)["same as clicks"]


@pytest.mark.parametrize("change, fails", [
    ("right interface distance +2 mm", "same as clicks"),
    ("water index 1.33 instead of 1.341", "mean within 0.1 %"),
])
def test_acceptance_fails_with_a_wrong_rig(sample, change, fails):
    """The mutation check: the same seeds measured with a wrong rig do not pass the acceptance."""
    rig_dict, _rig, scenes, clicks_mm, detections = sample
    wrong = copy.deepcopy(rig_dict)
    if change.startswith("right interface"):
        wrong["right"]["port"]["interface_distance_m"] += 0.002
    else:
        for side in ("left", "right"):
            wrong[side]["port"]["n_water"] = 1.33
    values = seeded_mm(StereoRig.from_dict(wrong), detections, scenes)
    assert acceptance(values, clicks_mm)[fails] is False, values


def test_detection_in_no_set_is_named(sample, tmp_path):
    _rig_dict, rig, scenes, _clicks_mm, detections = sample
    path = coco(tmp_path, [{"image_id": 1, "category_id": 3, "keypoints": [10, 20, 2, 30, 40, 2]}],
                images=[{"id": 1, "file_name": "dive/left/0000.png"}])
    with pytest.raises(DetectionError, match="'dive/left/0000.png' is in none of the sets"):
        clicked_from_detections(rig, read_detections(path), scenes)
    with pytest.raises(DetectionError, match="refine"):
        clicked_from_detections(rig, detections, scenes, refine="snap")


# ---------------------------------------------------------------- project.json "quality"

def write_project(folder, **changes):
    d = json.loads((SAMPLE / "project.json").read_text())
    d.update(changes)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "project.json").write_text(json.dumps(d))
    return folder


def test_project_quality_rules(tmp_path):
    p = load_project(write_project(tmp_path / "p", quality={"max_gap_mm": 2.5, "max_range_m": 0}))
    assert p.quality == QualityRules(max_gap_mm=2.5, max_range_m=0)
    assert load_project(SAMPLE).quality == QualityRules()
    cols = dataset_columns([rec(gap_mm=3.0, range_m=9.0)], p.quality)
    assert cols["quality"].tolist() == ["ray gap 3.00 mm > 2.5 mm"]


@pytest.mark.parametrize("quality, message", [
    ({"max_gap": 2.0}, "quality must be .* with rules from max_sigma_pct"),
    ({"max_gap_mm": -1.0}, "max_gap_mm: expected a number >= 0"),
    ({"max_range_m": "far"}, "quality: max_range_m"),
    ([1, 2], "quality must be"),
])
def test_project_quality_errors(tmp_path, quality, message):
    with pytest.raises(ProjectError, match=message):
        load_project(write_project(tmp_path / "p", quality=quality))


def test_quality_rule_thresholds_are_inclusive_and_combine():
    rules = QualityRules()
    at = rec(sigma_mm=2.0, range_m=5.0, gap_mm=5.0, reprojection_px=1.0)  # 100 mm: sigma exactly 2 %
    assert rules.failures(at) == []
    over = rec(sigma_mm=2.01, range_m=5.01, gap_mm=5.01, reprojection_px=1.01)
    assert rules.failures(over) == ["sigma 2.01 % > 2 %", "range 5.01 m > 5 m", "ray gap 5.01 mm > 5 mm",
                                    "reprojection 1.01 px > 1 px"]
    assert rules.failures(rec(value_mm=0.0, sigma_mm=5.0)) == []  # no share of a zero length
    assert rules.failures(rec(value_mm=0.5, sigma_mm=0.011)) == ["sigma 2.20 % > 2 %"]  # a length under 1 mm
    columns = dataset_columns([over, at])
    assert columns["quality"].tolist() == ["; ".join(rules.failures(over)), "pass"]
    assert columns["frame"].dtype == int and columns["label"].dtype == object


def test_a_record_knows_its_kinds_and_frames():
    with pytest.raises(DatasetError, match=r"^t: kind must be one of length, height, plane, count, got 'area'$"):
        rec("area")
    assert rec(frame=0, pair="frame_000125.png").frame == 0  # a frame given is kept, 0 included
    assert rec(pair="frame_000125.png").frame == 125
    assert rec(left_image="/data/left/frame_000007.png").frame == 7
    assert rec(pair="0042.png", left_image="/x/frame_000009.png").frame == -1  # the pair's name decides
    assert rec().frame == -1
    r = rec(points=[[0, 0, 1], [1, 0, 1]], pixels=[[1, 2, 3, 4], [5, 6, 7, 8]])
    assert r.points_m.dtype == float and r.pixels.dtype == float and r.pixels.shape == (2, 4)


def test_dataset_files_are_not_replaced_and_bad_ones_are_named(tmp_path):
    from uw_stereo_addon.io.files import OutputExistsError

    path = write_dataset(tmp_path / "m.csv", [rec()])
    with pytest.raises(OutputExistsError):
        write_dataset(path, [rec()])
    assert write_dataset(path, [rec(), rec()], overwrite=True) == path and len(read_dataset(path)) == 2
    header, rows = read_csv(path)
    text = path.read_text().splitlines()
    (tmp_path / "short.csv").write_text(text[0] + "\n" + ",".join(text[1].split(",")[:5]) + "\n")
    with pytest.raises(DatasetError, match=rf"short\.csv: line 2: 5 cells, the header has {len(header)}$"):
        read_dataset(tmp_path / "short.csv")
    (tmp_path / "other.csv").write_text("uid,label\na,b\n")
    with pytest.raises(DatasetError, match=r"other\.csv: not a uw-stereo measurement table: no column kind, set, "):
        read_dataset(tmp_path / "other.csv")


def test_dataset_cells_that_are_not_measurements_are_named(tmp_path):
    path = write_dataset(tmp_path / "m.csv", [rec()])
    header, rows = read_csv(path)
    for column, value, match in (("value_mm", "inf", r"line 2: column value_mm: expected a finite number or a blank, "
                                                     r"got 'inf'$"),
                                 ("points_m", "[" * 5000 + "]" * 5000, r"line 2: points_m or pixels nested too deeply$")):
        row = dict(zip(header, rows[0]))
        row[column] = value
        bad = tmp_path / f"bad_{column}.csv"
        with open(bad, "w", newline="") as f:
            csv.writer(f).writerows([header, [row[c] for c in header]])
        with pytest.raises(DatasetError, match=match):
            read_dataset(bad)
    back = read_dataset(path)[0]
    assert back.points_m.dtype == float and back.pixels.shape == (0, 4) and back.pixels.dtype == float
