"""Detections as measurement seeds: each left-image detection becomes a length through its
keypoints (measurement.detections), its right points found on the exact epipolar curves (from a
right-image detection of the same category where one lies on the curves, else by searching along
them), then refined as the user asks and measured exactly as clicks are (project.results).

Pixels are OpenCV pixels of the ORIGINAL images; sets are folders with left/ and right/.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry.rig import StereoRig
from ..imaging.imagesets import load_grey, read_stereo_set
from ..measurement.clicks import curve_distance_px, epipolar_curve, nearest_saddle
from ..measurement.detections import Detection, DetectionError
from ..measurement.measures import MeasurementError
from .clicks import Clicked, match_along_curves
from .config import CURVE_RANGE_M

SEED_REFINE = ("none", "corner", "match")  # the refine modes (config.REFINE) a length's points may ask
MAX_PAIR_PX = 20.0  # a right detection pairs with a left one when its points lie this close to the curves
SNAP_RADIUS_PX = 8  # a detector's point may lie this far from its corner (a click: 4 px, refine_saddle's reach)


def locate(detections: list[Detection], scenes: dict) -> dict:
    """{(set, pair): {"left": [Detection], "right": [Detection]}}: each detection's image found in
    the sets (``scenes`` {name: folder}) by its path: absolute, or relative to the set folder
    ("left/0000.png"), or ending in the set's name ("bar/left/0000.png")."""
    index = {}
    for name, folder in scenes.items():
        s = read_stereo_set(folder)
        for pair, left, right in zip(s.names, s.left_paths, s.right_paths):
            for side, path in (("left", left), ("right", right)):
                index[Path(path).resolve()] = (name, pair, side)
    located: dict = {}
    for d in detections:
        hit = _find(d.image, index, scenes)
        if hit is None:
            raise DetectionError(f"detection image '{d.image}' is in none of the sets ({', '.join(scenes)}); name it "
                                 f"as the set folder holds it, e.g. left/0000.png")
        name, pair, side = hit
        located.setdefault((name, pair), {"left": [], "right": []})[side].append(d)
    return located


def _find(image: str, index: dict, scenes: dict):
    p = Path(image)
    if p.is_absolute():
        return index.get(p.resolve())
    for name, folder in scenes.items():
        for candidate in (Path(folder) / p, Path(folder).parent / p):
            hit = index.get(candidate.resolve())
            if hit is not None and hit[0] == name:
                return hit
    return None


def clicked_from_detections(rig: StereoRig, detections: list[Detection], scenes: dict, *,
                            refine: str = "match") -> list[Clicked]:
    """The left-image detections as length measurements ready for results.measure_clicks: left
    points the detection's (Detection.seed_points; with ``refine`` 'corner' moved onto the nearest
    checker corner), right points matched along their exact epipolar curves (near the paired right
    detection's points, else along the whole curve). Each point then asks ``refine`` of
    project.clicks.refine_clicks: 'corner' (both onto the corners), 'match' (the curve match kept)
    or 'none'."""
    out = []
    for (set_name, pair), sides in locate(detections, scenes).items():
        s = read_stereo_set(scenes[set_name])
        k = s.names.index(pair)
        out += clicked_in_pair(rig, set_name, pair, load_grey(s.left_paths[k]), load_grey(s.right_paths[k]),
                               sides["left"], sides["right"], refine=refine)
    return out


def clicked_in_pair(rig: StereoRig, set_name: str, pair: str, left_image: np.ndarray, right_image: np.ndarray,
                    lefts: list[Detection], rights: list[Detection], *, refine: str = "match") -> list[Clicked]:
    """:func:`clicked_from_detections` for one pair: its left- and right-image detections, its
    images (grey) in hand."""
    if refine not in SEED_REFINE:
        raise DetectionError(f"refine: expected one of {', '.join(SEED_REFINE)}, got '{refine}'")
    out, counts = [], {}
    for det, right_guess in _paired(rig, lefts, rights):
        left = det.seed_points
        if refine == "corner":  # the left points onto their corners first: the curves then run through them
            try:
                left = np.array([nearest_saddle(left_image, q, radius=SNAP_RADIUS_PX) for q in left])
            except MeasurementError as e:
                raise DetectionError(f"{det.category} in {set_name}/left/{pair}: {e}") from None
        right = np.full_like(left, np.nan) if right_guess is None else right_guess
        right, _ = match_along_curves(rig, left_image, right_image, left, right, range(len(left)))
        counts[det.category] = counts.get(det.category, 0) + 1
        names = list(det.keypoint_names[:len(left)]) if len(det.keypoint_names) >= len(left) else \
            [f"p{i + 1}" for i in range(len(left))]
        out.append(Clicked(set_name, pair, f"{det.category} {counts[det.category]} ({pair})", "length", names,
                           [refine] * len(left), left.tolist(), right.tolist(), source="detections"))
    return out


def _paired(rig: StereoRig, lefts: list[Detection], rights: list[Detection]):
    """(left detection, right points (K, 2) or None) for every left detection: each right detection
    of the same category and number of points used once, the closest to the left points' curves
    first, none farther than MAX_PAIR_PX (median over the points)."""
    costs = []
    for i, L in enumerate(lefts):
        lp = L.seed_points
        curves = [epipolar_curve(rig, q, CURVE_RANGE_M) for q in lp]
        for j, R in enumerate(rights):
            rp = R.seed_points
            if R.category != L.category or len(rp) != len(lp):
                continue
            cost = float(np.median([curve_distance_px(c, q) for c, q in zip(curves, rp)]))
            if cost <= MAX_PAIR_PX:
                costs.append((cost, i, j))
    chosen, used = {}, set()
    for _, i, j in sorted(costs):
        if i not in chosen and j not in used:
            chosen[i] = rights[j].seed_points
            used.add(j)
    return [(L, chosen.get(i)) for i, L in enumerate(lefts)]
