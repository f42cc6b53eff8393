"""Detections from a detector, read as measurement seeds: boxes or keypoints per image, from COCO
JSON (``images``, ``annotations`` with ``bbox`` and/or ``keypoints``, ``categories``) or from CSV
(columns ``image``, ``category``, optional ``score``, keypoints ``x1, y1, x2, y2, ...`` and/or a box
``box_x, box_y, box_w, box_h``). docs/measurements.md describes both.

Pixels are returned as OpenCV pixels of the ORIGINAL images ((0, 0) the centre of the top-left
pixel). ``pixel_origin="corner"`` reads files whose (0, 0) is the top-left corner of the image
(subtracts 0.5 px); the default "centre" takes the coordinates as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..io.jsonfile import read_json
from ..io.tables import TableError, read_text_table


class DetectionError(UWStereoError, ValueError):
    """A detections file that cannot be read, or a detection that cannot seed a measurement."""


@dataclass
class Detection:
    """One detected object in one image: ``keypoints`` (K, 2) px (NaN where not visible) and/or
    ``box`` (x, y, w, h) px; ``image`` as the file names it."""

    image: str
    category: str
    keypoints: np.ndarray
    box: tuple | None = None
    score: float = float("nan")
    keypoint_names: tuple = ()

    @property
    def seed_points(self) -> np.ndarray:
        """The points a length is measured through: the visible keypoints in order, or for a box
        without keypoints the two ends of its long middle line (rough: a box does not mark ends)."""
        visible = self.keypoints[np.all(np.isfinite(self.keypoints), axis=1)] if len(self.keypoints) else []
        if len(visible) >= 2:
            return np.asarray(visible)
        if self.box is None:
            raise DetectionError(f"{self.image}: a {self.category} detection with fewer than 2 visible keypoints "
                                 f"and no box cannot seed a length")
        x, y, w, h = self.box
        if w >= h:
            return np.array([[x, y + h / 2], [x + w, y + h / 2]])
        return np.array([[x + w / 2, y], [x + w / 2, y + h]])


def read_detections(path, *, pixel_origin: str = "centre") -> list[Detection]:
    """The detections of a COCO JSON (.json) or CSV (.csv) file, in file order."""
    path = Path(path)
    if pixel_origin not in ("centre", "corner"):
        raise DetectionError(f"pixel_origin: expected 'centre' or 'corner', got '{pixel_origin}'")
    shift = 0.5 if pixel_origin == "corner" else 0.0
    if path.suffix.lower() == ".json":
        out = _read_coco(path)
    elif path.suffix.lower() == ".csv":
        out = _read_csv(path)
    else:
        raise DetectionError(f"{path}: detections are read from COCO JSON (.json) or CSV (.csv)")
    for d in out:
        d.keypoints = d.keypoints - shift
        if d.box is not None:
            d.box = (d.box[0] - shift, d.box[1] - shift, d.box[2], d.box[3])
    return out


def _read_coco(path: Path) -> list[Detection]:
    doc = read_json(path, DetectionError, what="COCO file")
    if not isinstance(doc, dict) or not all(isinstance(doc.get(k), list) for k in ("images", "annotations")):
        raise DetectionError(f"{path}: not a COCO file (no 'images' and 'annotations' lists)")
    try:
        images = {im["id"]: str(im["file_name"]) for im in doc["images"]}
        categories = {c["id"]: c for c in doc.get("categories", [])}
        out = []
        for k, a in enumerate(doc["annotations"]):
            where = f"{path}: annotation {k + 1}"
            if not isinstance(a, dict):
                raise DetectionError(f"{where}: expected an object (image_id, category_id, bbox, keypoints), "
                                     f"got a {type(a).__name__}")
            if a.get("image_id") not in images:
                raise DetectionError(f"{where}: image_id {a.get('image_id')!r} is not in 'images'")
            cat = categories.get(a.get("category_id"), {})
            kp = np.array(a.get("keypoints") or [], dtype=float)
            if len(kp) % 3:
                raise DetectionError(f"{where}: keypoints must be x, y, visibility triples ({len(kp)} numbers)")
            kp = kp.reshape(-1, 3)
            points = np.where(kp[:, 2:3] > 0, kp[:, :2], np.nan)  # visibility 0: not labelled
            box = a.get("bbox")
            out.append(Detection(images[a["image_id"]], str(cat.get("name", a.get("category_id", ""))), points,
                                 _box(box, where) if box else None, float(a.get("score", math.nan)),
                                 tuple(cat.get("keypoints", ()))))
    except (KeyError, TypeError, ValueError, OverflowError) as e:  # OverflowError: an integer beyond the floats
        if isinstance(e, DetectionError):
            raise
        raise DetectionError(f"{path}: not a COCO file ({type(e).__name__}: {e})") from None
    _check(out, path)
    return out


def _read_csv(path: Path) -> list[Detection]:
    try:
        header, rows = read_text_table(path)
    except TableError as e:
        raise DetectionError(str(e)) from None
    for need in ("image", "category"):
        if need not in header:
            raise DetectionError(f"{path}: no column '{need}'; expected image, category, then keypoints x1, y1, "
                                 f"x2, y2, ... and/or box_x, box_y, box_w, box_h")
    n_kp = 0
    while f"x{n_kp + 1}" in header and f"y{n_kp + 1}" in header:
        n_kp += 1
    has_box = all(c in header for c in ("box_x", "box_y", "box_w", "box_h"))
    if not n_kp and not has_box:
        raise DetectionError(f"{path}: neither keypoint columns (x1, y1, ...) nor box columns (box_x, box_y, box_w, "
                             f"box_h)")
    out = []
    for line, row in enumerate(rows, start=2):
        cell = dict(zip(header, row))
        if "image" not in cell or "category" not in cell:
            raise DetectionError(f"{path}: line {line}: {len(row)} cells, too few for the image and category columns")
        try:
            kp = np.array([[_float(cell.get(f"x{i}")), _float(cell.get(f"y{i}"))] for i in range(1, n_kp + 1)])
            box = _box([_float(cell.get(c)) for c in ("box_x", "box_y", "box_w", "box_h")], f"{path}: line {line}") \
                if has_box and cell.get("box_x", "").strip() else None
            out.append(Detection(cell["image"], cell["category"], kp.reshape(-1, 2), box,
                                 _float(cell.get("score"))))
        except ValueError as e:
            if isinstance(e, DetectionError):
                raise
            raise DetectionError(f"{path}: line {line}: {e}") from None
    _check(out, path)
    return out


def _float(text) -> float:
    return float(text) if text is not None and str(text).strip() else math.nan


def _box(values, where: str) -> tuple:
    b = tuple(float(v) for v in values)
    if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[2] < 0 or b[3] < 0:
        raise DetectionError(f"{where}: a box is x, y, width, height (finite, width and height >= 0), got {values}")
    return b


def _check(detections: list[Detection], path: Path) -> None:
    if not detections:
        raise DetectionError(f"{path}: no detections in it")
    for d in detections:
        if np.any(np.isinf(d.keypoints)):
            raise DetectionError(f"{path}: {d.image}: keypoints must be finite numbers")
        if math.isinf(d.score):
            raise DetectionError(f"{path}: {d.image}: score must be a finite number (or left out), got {d.score}")
