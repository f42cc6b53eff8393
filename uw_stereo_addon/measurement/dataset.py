"""Measurements as a field dataset: one :class:`Record` per measurement (a length, a height, a plane
or a count) with where and when it was made (set, pair, images, frame, time), how precise it is
(sigma and its parts, range, ray gap, reprojection error, its direction from the cameras), the
user's fields (species or class, number, comment) and the :class:`QualityRules` it passes or
fails. Written and read as CSV (:func:`write_dataset` / :func:`read_dataset`: a lossless round
trip) and written in the column layout of the common stereo-video fish-measurement tools
(:func:`write_fish_table`; docs/measurements.md gives the mapping).

Frames and units: points in metres in the left camera's OpenCV frame (x right, y down, z forward,
origin at its centre of projection); pixels (x_left, y_left, x_right, y_right) in the ORIGINAL
images; values and sigmas in mm (a plane's value: its RMS residual, mm; a count's: none).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..io.tables import read_text_table, write_table

KINDS = ("length", "height", "plane", "count")
NAN = float("nan")


class DatasetError(UWStereoError, ValueError):
    """A measurement table that cannot be read as a uw-stereo dataset, or a record that makes no sense."""


@dataclass
class Record:
    """One measurement. ``points_m`` (N, 3): a length's polyline, a height's top and foot, a plane's
    points, a count's point; ``pixels`` (N, 4) the ORIGINAL pixels they came from (empty for a
    measurement on a model). NaN: not known."""

    label: str
    kind: str
    value_mm: float
    points_m: np.ndarray
    pixels: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    sigma_mm: float = NAN
    sigma_pixels_mm: float = NAN
    sigma_calibration_mm: float = NAN
    range_m: float = NAN
    gap_mm: float = NAN
    reprojection_px: float = NAN
    uid: str = ""
    set: str = ""
    pair: str = ""
    left_image: str = ""
    right_image: str = ""
    frame: int = -1
    time_s: float = NAN
    number: int = 1
    species: str = ""
    comment: str = ""
    source: str = ""
    warnings: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise DatasetError(f"{self.label}: kind must be one of {', '.join(KINDS)}, got '{self.kind}'")
        self.points_m = np.asarray(self.points_m, dtype=float).reshape(-1, 3)  # kept exact in the CSV (JSON
        self.pixels = np.asarray(self.pixels, dtype=float).reshape(-1, 4)  # floats), so what is derived reads back
        if len(self.points_m) == 0 or not np.all(np.isfinite(self.points_m)):
            raise DatasetError(f"{self.label}: a measurement needs finite 3-D points (m)")
        if not math.isfinite(self.range_m):
            self.range_m = float(np.linalg.norm(self.middle_m))
        if self.frame < 0:
            self.frame = frame_number(self.pair or Path(self.left_image).name)

    @property
    def middle_m(self) -> np.ndarray:
        """The mean of the points (m, left camera frame)."""
        return self.points_m.mean(axis=0)

    @property
    def axis(self) -> np.ndarray | None:
        """The unit vector the measurement runs along (a length: first to last point; a height: foot
        to top; a plane: its normal), None for a count."""
        if self.kind == "count" or len(self.points_m) < 2:
            return None
        if self.kind == "plane":
            centred = self.points_m - self.middle_m
            v = np.linalg.svd(centred, full_matrices=False)[2][-1]
        else:
            v = self.points_m[0] - self.points_m[-1] if self.kind == "height" else self.points_m[-1] - self.points_m[0]
        n = np.linalg.norm(v)
        return v / n if n > 0 else None

    @property
    def direction_deg(self) -> float:
        """Angle (deg) between the left camera's optical axis and the line of sight to the middle:
        0 in the middle of the view, larger towards its edges."""
        m = self.middle_m
        return float(np.degrees(np.arctan2(np.hypot(m[0], m[1]), m[2])))

    @property
    def obliquity_deg(self) -> float:
        """How far (deg) the measurement is turned from facing the cameras: for a length or a height,
        the angle between its axis and the plane square to the line of sight (0: across the view,
        90: pointing at the cameras); for a plane, between its normal and the line of sight. NaN for
        a count."""
        a = self.axis
        if a is None:
            return NAN
        sight = self.middle_m / np.linalg.norm(self.middle_m)
        along = abs(float(a @ sight))
        return float(np.degrees(np.arccos(min(along, 1.0)) if self.kind == "plane" else np.arcsin(min(along, 1.0))))


def frame_number(name: str) -> int:
    """The frame number in a frame pair's name (``frame_000125.png``: 125, as the video import
    writes them), -1 for any other name."""
    m = re.search(r"frame_(\d+)", name or "")
    return int(m.group(1)) if m else -1


@dataclass(frozen=True)
class QualityRules:
    """The thresholds a measurement must meet; 0 switches a rule off. Defaults suit a rig of a
    0.1-0.3 m baseline measuring at 0.5-5 m."""

    max_sigma_pct: float = 2.0  # sigma over this share of a length fails it (lengths only)
    max_range_m: float = 5.0  # farther from the left camera than this
    max_gap_mm: float = 5.0  # the two rays of a point pass farther apart than this
    max_obliquity_deg: float = 60.0  # turned farther than this from facing the cameras (lengths only: a
    # height is mostly seen from above, along its axis)
    max_reprojection_px: float = 1.0  # a point reprojects farther than this from its pixels

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise DatasetError(f"quality rule {f.name}: expected a number >= 0 (0: off), got {v!r}")

    def failures(self, r: Record) -> list[str]:
        """The rules ``r`` fails, each with its numbers (empty: it passes). Unknown values pass."""
        out = []
        if self.max_sigma_pct and r.kind == "length" and r.value_mm > 0 \
                and r.sigma_mm / r.value_mm * 100 > self.max_sigma_pct:
            out.append(f"sigma {r.sigma_mm / r.value_mm * 100:.2f} % > {self.max_sigma_pct:g} %")
        if self.max_range_m and r.range_m > self.max_range_m:
            out.append(f"range {r.range_m:.2f} m > {self.max_range_m:g} m")
        if self.max_gap_mm and r.gap_mm > self.max_gap_mm:
            out.append(f"ray gap {r.gap_mm:.2f} mm > {self.max_gap_mm:g} mm")
        if self.max_obliquity_deg and r.kind == "length" and r.obliquity_deg > self.max_obliquity_deg:
            out.append(f"obliquity {r.obliquity_deg:.0f} deg > {self.max_obliquity_deg:g} deg")
        if self.max_reprojection_px and r.reprojection_px > self.max_reprojection_px:
            out.append(f"reprojection {r.reprojection_px:.2f} px > {self.max_reprojection_px:g} px")
        return out


# the dataset's columns, in order: what write_dataset writes and read_dataset needs
STORED = ("uid", "label", "kind", "set", "pair", "left_image", "right_image", "frame", "time_s", "value_mm",
          "sigma_mm", "sigma_pixels_mm", "sigma_calibration_mm", "range_m", "gap_mm", "reprojection_px", "number",
          "species", "comment", "source", "warnings")
DERIVED = ("direction_deg", "obliquity_deg", "quality")  # written for the reader, recomputed on reading
COLUMNS = STORED[:16] + DERIVED + STORED[16:] + ("points_m", "pixels")
_TEXT = {"uid", "label", "kind", "set", "pair", "left_image", "right_image", "species", "comment", "source",
         "warnings", "quality", "points_m", "pixels"}
_INT = {"frame", "number"}


def dataset_columns(records: list[Record], rules: QualityRules = QualityRules()) -> dict[str, np.ndarray]:
    """The table of ``records``: :data:`COLUMNS`, each an array (a value not known: a blank cell)."""
    rows = {c: [] for c in COLUMNS}
    for r in records:
        for c in COLUMNS:
            if c == "quality":
                v = "; ".join(rules.failures(r)) or "pass"
            elif c in ("points_m", "pixels"):
                v = json.dumps(getattr(r, c).tolist())
            else:
                v = getattr(r, c)
            rows[c].append(v)
    def column(c, values):
        if c in _TEXT or c in _INT:
            return np.array(values, dtype=object if c in _TEXT else int)
        return np.array([float(v) if math.isfinite(v) else "" for v in values], dtype=object)  # blank: not known
    return {c: column(c, v) for c, v in rows.items()}


def write_dataset(path, records: list[Record], rules: QualityRules = QualityRules(), *,
                  overwrite: bool = False) -> Path:
    """``records`` as a CSV of :data:`COLUMNS` (written atomically; an existing file only with
    ``overwrite``)."""
    return write_table(path, dataset_columns(records, rules), overwrite=overwrite)


def read_dataset(path) -> list[Record]:
    """The records of a CSV written by :func:`write_dataset` (the derived columns are recomputed,
    so a file edited by hand cannot carry a stale quality verdict)."""
    header, rows = read_text_table(path)
    missing = [c for c in STORED + ("points_m", "pixels") if c not in header]
    if missing:
        raise DatasetError(f"{path}: not a uw-stereo measurement table: no column {', '.join(missing)}")
    records = []
    for line, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise DatasetError(f"{path}: line {line}: {len(row)} cells, the header has {len(header)}")
        values = dict(zip(header, row))
        try:
            kw = {c: _parse(c, values[c]) for c in STORED}
            kw["points_m"] = np.array(json.loads(values["points_m"]), dtype=float)
            kw["pixels"] = np.array(json.loads(values["pixels"]) or np.zeros((0, 4)), dtype=float)
            records.append(Record(**kw))
        except (ValueError, TypeError, OverflowError) as e:  # DatasetError is a ValueError too; OverflowError:
            raise DatasetError(f"{path}: line {line}: {e}") from None  # a point beyond the floats
        except RecursionError:
            raise DatasetError(f"{path}: line {line}: points_m or pixels nested too deeply") from None
    return records


def _parse(column: str, text: str):
    if column in _TEXT:
        return text
    if column in _INT:
        return int(text)
    value = float(text) if text.strip() else NAN
    if math.isinf(value):  # NaN (or a blank) is "not known"; an infinity is not a measurement
        raise DatasetError(f"column {column}: expected a finite number or a blank, got {text[:40]!r}")
    return value


# the fish-measurement tools' length table (EventMeasure-style; docs/measurements.md): column -> value
FISH_COLUMNS = ("OpCode", "Filename", "Frame", "Time (mins)", "Length (mm)", "Precision (mm)", "RMS (mm)",
                "Range (mm)", "Direction (deg)", "MidX (mm)", "MidY (mm)", "MidZ (mm)", "Family", "Genus",
                "Species", "Number", "Comment")


def write_fish_table(path, records: list[Record], *, overwrite: bool = False) -> tuple[Path, int]:
    """The lengths and counts of ``records`` in the fish-measurement tools' column layout
    (:data:`FISH_COLUMNS`; a count has no length); heights and planes are left out. Returns (path,
    the number of records left out)."""
    kept = [r for r in records if r.kind in ("length", "count")]
    rows = {c: [] for c in FISH_COLUMNS}
    for r in kept:
        genus, _, species = r.species.strip().partition(" ")
        mid = r.middle_m * 1e3
        values = (r.set, Path(r.left_image).name or r.pair, r.frame if r.frame >= 0 else "",
                  "" if not math.isfinite(r.time_s) else r.time_s / 60.0,
                  r.value_mm if r.kind == "length" else "", r.sigma_mm if r.kind == "length" else "",
                  r.gap_mm, r.range_m * 1e3, r.direction_deg, mid[0], mid[1], mid[2], "", genus, species, r.number,
                  "; ".join(v for v in (r.label, r.comment) if v))
        for c, v in zip(FISH_COLUMNS, values):
            rows[c].append("" if isinstance(v, float) and not math.isfinite(v) else v)  # the tools read blanks
    return write_table(path, {c: np.array(v, dtype=object) for c, v in rows.items()}, overwrite=overwrite), \
        len(records) - len(kept)
