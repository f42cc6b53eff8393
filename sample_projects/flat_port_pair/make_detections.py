"""Write detections.json: what a keypoint detector could report for the bar set, as COCO JSON.

Each bar pair's two ends, in both images, placed at the ends clicked in clicks.csv moved by a
detector's error (Gaussian, ``--sigma`` px per coordinate, seeded), category "scale bar" with the
keypoints "end a" and "end b" (visibility 2); image paths relative to this folder
(bar/left/0000.png). Pixels with (0, 0) at the centre of the top-left pixel (read with the default
pixel_origin "centre"). The measurements they seed (measure --detections, refine corner) must reach
the values the clicks reach: tests/core/test_field_dataset.py checks it.

    .venv/bin/python sample_projects/flat_port_pair/make_detections.py [--sigma 1.5] [--seed 7]
"""

import argparse
import csv
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sigma", type=float, default=1.5, help="detector error per coordinate (px)")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    ends: dict = {}
    with open(HERE / "clicks.csv", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if row["set"] == "bar":
                ends.setdefault(row["pair"], []).append([float(row[c]) for c in ("x_left", "y_left", "x_right",
                                                                                  "y_right")])
    images, annotations = [], []
    for pair, points in sorted(ends.items()):
        points = np.array(points) + rng.normal(0.0, args.sigma, (len(points), 4))
        for side, cols in (("left", slice(0, 2)), ("right", slice(2, 4))):
            image_id = len(images) + 1
            images.append({"id": image_id, "file_name": f"bar/{side}/{pair}", "width": 800, "height": 600})
            kp = [round(float(v), 2) for p in points[:, cols] for v in (*p, 2)]
            xy = points[:, cols]
            lo, hi = xy.min(axis=0) - 10, xy.max(axis=0) + 10
            annotations.append({"id": len(annotations) + 1, "image_id": image_id, "category_id": 1,
                                "keypoints": kp, "num_keypoints": len(points), "score": 0.9,
                                "bbox": [round(float(v), 2) for v in (*lo, *(hi - lo))]})
    doc = {"info": {"description": "stand-in detections of the bar set's scale-bar ends (make_detections.py)"},
           "images": images, "annotations": annotations,
           "categories": [{"id": 1, "name": "scale bar", "keypoints": ["end a", "end b"], "skeleton": [[1, 2]]}]}
    (HERE / "detections.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {HERE / 'detections.json'}: {len(annotations)} detections in {len(images)} images")


if __name__ == "__main__":
    main()
