"""The points a user clicked for each measurement (``clicks.csv``), checked against the project's
sets, and refined as each point asks (checker corner, match along the epipolar curve, base plane
and top fitted to both images).

Pixels are OpenCV pixels of the ORIGINAL images ((0, 0) is the centre of the top-left pixel).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry.rig import StereoRig
from ..imaging.imagesets import read_stereo_set
from ..measurement.clicks import epipolar_curve, refine_along_curve, refine_saddle
from ..measurement.measures import MeasurementError
from ..measurement.photometric import refine_height
from .config import CURVE_RANGE_M, MIN_MATCH_SCORE, REFINE, ProjectError

CLICK_COLUMNS = ("set", "pair", "measurement", "kind", "point", "refine", "x_left", "y_left", "x_right", "y_right")


@dataclass
class Clicked:
    """One measurement's clicks: kind 'length' (a polyline through the points in order) or 'height'
    (the first point above the plane through the others); pixels (N, 2), ORIGINAL images."""

    set: str
    pair: str
    name: str
    kind: str
    points: list = field(default_factory=list)
    refine: list = field(default_factory=list)
    left: list = field(default_factory=list)
    right: list = field(default_factory=list)
    source: str = "clicks"  # or "detections" (project.seeds)


def read_clicks(path, scenes: dict) -> list[Clicked]:
    """The measurements of a clicks CSV (columns :data:`CLICK_COLUMNS`), in file order."""
    path = Path(path)
    try:
        rows = list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8-sig"))))
    except (OSError, UnicodeDecodeError) as e:
        raise ProjectError(f"{path}: cannot read it ({e})") from None
    except csv.Error as e:  # e.g. a cell longer than the csv module's field limit
        raise ProjectError(f"{path}: not a CSV table ({e})") from None
    if not rows:
        raise ProjectError(f"{path}: no clicks in it")
    missing = [c for c in CLICK_COLUMNS if c not in rows[0]]
    if missing:
        raise ProjectError(f"{path}: no column {', '.join(missing)}; expected {', '.join(CLICK_COLUMNS)}")
    out: dict = {}
    for line, r in enumerate(rows, start=2):
        if r["set"] not in scenes:
            raise ProjectError(f"{path}: line {line}: set '{r['set']}' is not one of the project's scene sets "
                               f"({', '.join(scenes) or 'none'})")
        if r["kind"] not in ("length", "height") or r["refine"] not in REFINE:
            raise ProjectError(f"{path}: line {line}: kind must be length or height and refine one of "
                               f"{', '.join(REFINE)}, got '{r['kind']}', '{r['refine']}'")
        try:
            px = [float(r[c]) for c in ("x_left", "y_left", "x_right", "y_right")]
        except (TypeError, ValueError):
            raise ProjectError(f"{path}: line {line}: the pixel columns must be numbers") from None
        if not np.all(np.isfinite(px)):
            raise ProjectError(f"{path}: line {line}: the pixel columns must be finite numbers, got {px}")
        m = out.setdefault((r["set"], r["pair"], r["measurement"]), Clicked(r["set"], r["pair"], r["measurement"], r["kind"]))
        if m.kind != r["kind"]:
            raise ProjectError(f"{path}: line {line}: measurement '{m.name}' is both {m.kind} and {r['kind']}")
        m.points.append(r["point"])
        m.refine.append(r["refine"])
        m.left.append(px[:2])
        m.right.append(px[2:])
    return list(out.values())


def check_clicked(clicked: list[Clicked], scenes: dict) -> None:
    """Before any work: every clicked pair exists in its set and every measurement has enough points."""
    names, sizes = {}, {}
    for m in clicked:
        if m.set not in names:
            stereo_set = read_stereo_set(scenes[m.set])
            names[m.set], sizes[m.set] = set(stereo_set.names), stereo_set.image_size
        if m.pair not in names[m.set]:
            raise ProjectError(f"clicks: {m.name}: set {m.set} has no pair {m.pair}")
        w, h = sizes[m.set]  # the image headers' size: a click outside it is refused now, not after calibrating
        for side, clicks in (("left", m.left), ("right", m.right)):
            for k, (x, y) in enumerate(clicks):
                if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
                    raise ProjectError(f"clicks: {m.name} ({m.set}/{m.pair}): {side} click {k + 1} at ({x:.1f}, "
                                       f"{y:.1f}) px is outside the {w}x{h} image")
        need = 2 if m.kind == "length" else 4
        if len(m.left) < need:
            raise ProjectError(f"clicks: {m.name} ({m.set}/{m.pair}): a {m.kind} needs at least {need} points, "
                               f"got {len(m.left)}")
        for k, how in enumerate(m.refine):
            if how == "top" and (m.kind != "height" or k > 0):
                raise ProjectError(f"clicks: {m.name}, {m.points[k]}: refine 'top' is for a height's top (its "
                                   f"first point)")
            if how == "plane" and (m.kind != "height" or k == 0):
                raise ProjectError(f"clicks: {m.name}, {m.points[k]}: refine 'plane' is for a height's base points")
        if 0 < m.refine.count("plane") < 3:
            raise ProjectError(f"clicks: {m.name}: the base plane is fitted around 3 or more 'plane' points, "
                               f"{m.refine.count('plane')} given")


def refine_clicks(rig: StereoRig, m: Clicked, left_image: np.ndarray, right_image: np.ndarray):
    """The clicks of ``m`` refined as each point asks: 'corner' moves both clicks onto the nearest
    checker corner (the saddle point: refine_saddle; e.g. a scale bar's targets), 'match' keeps the left click and
    moves the right one to the best match along the left click's exact epipolar curve; 'plane' (a
    height's base points) and 'top' (its top) fit the substrate's plane and the specimen's top to
    both images (photometric.refine_height). Returns (left (N, 2), right (N, 2), warnings)."""
    left, right = np.array(m.left, float), np.array(m.right, float)
    for k, how in enumerate(m.refine):
        if how == "corner":
            for side, q, image in (("left", left, left_image), ("right", right, right_image)):
                try:
                    q[k] = refine_saddle(image, q[k])
                except MeasurementError as e:
                    raise MeasurementError(f"{m.name}, {m.points[k]}, {side} image: {e}") from None
    right, weak = match_along_curves(rig, left_image, right_image, left, right,
                                     [k for k, how in enumerate(m.refine) if how == "match"])
    warnings = [f"{m.points[k]}: the best match along the curve correlates only {score:.2f}" for k, score in weak]
    if "plane" in m.refine or "top" in m.refine:
        left, right, fitted = refine_height(rig, left_image, right_image, left, right,
                                            plane_points=[how == "plane" for how in m.refine[1:]],
                                            top=m.refine[0] == "top")
        warnings += fitted
    return left, right, warnings


def match_along_curves(rig: StereoRig, left_image: np.ndarray, right_image: np.ndarray, left, right, which):
    """The right clicks ``which`` (indices) moved to the best match of their left clicks along the
    left clicks' exact epipolar curves (over CURVE_RANGE_M; measures.refine_along_curve; a NaN right
    click: searched along the whole curve). ``left``, ``right`` (N, 2) ORIGINAL pixels. Returns
    (right (N, 2), [(index, correlation)] of the matches that correlate less than MIN_MATCH_SCORE)."""
    left, right = np.asarray(left, float), np.array(right, float)
    weak = []
    for k in which:
        curve = epipolar_curve(rig, left[k], CURVE_RANGE_M)
        guess = right[k] if np.all(np.isfinite(right[k])) else None
        right[k], score = refine_along_curve(left_image, right_image, left[k], curve, guess)
        if score < MIN_MATCH_SCORE:
            weak.append((k, score))
    return right, weak
