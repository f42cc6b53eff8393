"""Reading a detector's files (measurement/detections.py): what each field becomes and what each
refusal names, found by mutation testing (scripts/mutation_score.py)."""

import json

import numpy as np
import pytest

from uw_stereo_addon.measurement.detections import DetectionError, read_detections


def coco(tmp_path, annotations, categories=None, name="d.json"):
    doc = {"images": [{"id": 7, "file_name": "left/0001.png"}], "annotations": annotations,
           "categories": categories if categories is not None else
           [{"id": 3, "name": "fish", "keypoints": ["snout", "fork"]}]}
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_coco_fields(tmp_path):
    path = coco(tmp_path, [{"image_id": 7, "category_id": 3, "keypoints": [10, 20, 2, 30, 40, 0], "score": 0.9},
                           {"image_id": 7, "category_id": 5, "bbox": [1, 2, 0, 4]},
                           {"image_id": 7, "category_id": 3, "bbox": [1, 2, 30, 4], "keypoints": []}])
    a, b, c = read_detections(path)
    assert (a.image, a.category, a.keypoint_names, a.score) == ("left/0001.png", "fish", ("snout", "fork"), 0.9)
    assert a.keypoints.shape == (2, 2) and a.keypoints[0].tolist() == [10.0, 20.0] and np.isnan(a.keypoints[1]).all()
    assert a.box is None
    assert b.category == "5" and b.box == (1.0, 2.0, 0.0, 4.0) and b.keypoint_names == () and np.isnan(b.score)
    assert c.box == (1.0, 2.0, 30.0, 4.0) and c.keypoints.shape == (0, 2)
    assert c.seed_points.tolist() == [[1.0, 4.0], [31.0, 4.0]]  # the long middle line of the box
    d = read_detections(coco(tmp_path, [{"image_id": 7, "bbox": [0, 0, 1, 1]}], categories=[], name="e.json"))[0]
    assert d.category == ""
    shifted = read_detections(path, pixel_origin="corner")
    assert shifted[0].keypoints[0].tolist() == [9.5, 19.5] and shifted[2].box == (0.5, 1.5, 30.0, 4.0)


@pytest.mark.parametrize("annotation, match", [
    ([1, 2], r"annotation 2: expected an object \(image_id, category_id, bbox, keypoints\), got a list"),
    ({"image_id": 8, "bbox": [0, 0, 1, 1]}, r"annotation 2: image_id 8 is not in 'images'"),
    ({"image_id": 7, "keypoints": [1, 2, 2, 3]}, r"annotation 2: keypoints must be x, y, visibility triples \(4"),
    ({"image_id": 7, "bbox": [0, 0, -1, 1]}, r"annotation 2: a box is x, y, width, height"),
    ({"image_id": 7, "bbox": [0, 0, 1, -1]}, r"annotation 2: a box is x, y, width, height"),
    ({"image_id": 7, "bbox": [0, 0, 1]}, r"annotation 2: a box is x, y, width, height"),
    ({"image_id": 7, "bbox": [0, "nan", 1, 1]}, r"annotation 2: a box is x, y, width, height"),
    ({"image_id": 7, "keypoints": ["x", 1, 2]}, r"not a COCO file \(ValueError"),
    ({"image_id": 7, "keypoints": [1e400, 1, 2]}, r"keypoints must be finite numbers"),
    ({"image_id": 7, "bbox": [0, 0, 1, 1], "score": 1e400}, r"score must be a finite number"),
])
def test_coco_refusals_name_the_annotation(tmp_path, annotation, match):
    path = tmp_path / "d.json"
    doc = {"images": [{"id": 7, "file_name": "a.png"}], "categories": [],
           "annotations": [{"image_id": 7, "bbox": [0, 0, 1, 1]}, annotation]}
    path.write_text(json.dumps(doc).replace('"nan"', "NaN").replace("1e+400", "1e400"))
    with pytest.raises(DetectionError, match=match) as e:
        read_detections(path)
    assert str(e.value).startswith(str(path))


def test_csv_fields(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("image,category,score,x1,y1,x2,y2,x4,y4,box_x,box_y,box_w,box_h\n"
                    "a.png,fish,0.5,1,2,3,4,9,9,,,,\n"
                    "b.png,ray,,1,2,,,9,9,5,6,0,8\n")
    a, b = read_detections(path)
    assert (a.image, a.category, a.score, a.box) == ("a.png", "fish", 0.5, None)
    assert a.keypoints.tolist() == [[1.0, 2.0], [3.0, 4.0]]  # x4 without x3: not a keypoint column
    assert b.box == (5.0, 6.0, 0.0, 8.0) and np.isnan(b.score) and np.isnan(b.keypoints[1]).all()
    assert b.seed_points.tolist() == [[5.0, 6.0], [5.0, 14.0]]  # one visible keypoint: the box, tall
    boxes = tmp_path / "boxes.csv"
    boxes.write_text("image,category,box_x,box_y,box_w,box_h\nc.png,crab,0,0,4,10\n")
    (c,) = read_detections(boxes)
    assert c.keypoints.shape == (0, 2) and c.seed_points.tolist() == [[2.0, 0.0], [2.0, 10.0]]


@pytest.mark.parametrize("text, match", [
    ("image,x1,y1\na,1,2\n", r"no column 'category'"),
    ("category,x1,y1\na,1,2\n", r"no column 'image'"),
    ("image,category,x1\na,b,1\n", r"neither keypoint columns"),
    ("image,category,y1,x2\na,b,1,2\n", r"neither keypoint columns"),
    ("image,category,x1,y1\na,b,1,2\nc\n", r"line 3: 1 cells, too few"),
    ("image,category,x1,y1\na,b,1,zz\n", r"line 2: could not convert"),
    ("image,category,box_x,box_y,box_w,box_h\na,b,0,0,-2,1\n", r"line 2: a box is x, y, width, height"),
    ("image,category,x1,y1\n", r"no detections in it"),
    ("image,category,x1,y1\na,b,inf,2\n", r"a: keypoints must be finite numbers"),
])
def test_csv_refusals_name_the_line(tmp_path, text, match):
    path = tmp_path / "d.csv"
    path.write_text(text)
    with pytest.raises(DetectionError, match=match) as e:
        read_detections(path)
    assert str(e.value).startswith(str(path))


def test_files_of_other_kinds_and_origins_are_refused(tmp_path):
    with pytest.raises(DetectionError, match=r"detections are read from COCO JSON \(\.json\) or CSV"):
        read_detections(tmp_path / "d.txt")
    with pytest.raises(DetectionError, match=r"pixel_origin: expected 'centre' or 'corner', got 'top'"):
        read_detections(tmp_path / "d.csv", pixel_origin="top")


def test_csv_keypoints_are_counted_one_by_one_and_flat_boxes_are_boxes(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("image,category,x1,y1,x2,y2,x3,y3,box_x,box_y,box_w,box_h\na.png,eel,1,2,3,4,5,6,0,0,9,0\n")
    (a,) = read_detections(path)
    assert a.keypoints.tolist() == [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]] and a.box == (0.0, 0.0, 9.0, 0.0)
    coco_path = coco(tmp_path, [{"image_id": 7, "bbox": [0, 0, 3, 0]}])
    assert read_detections(coco_path)[0].box == (0.0, 0.0, 3.0, 0.0)
