"""The bridge between the scene's measurement list (``scene.uw_stereo.measurements``) and the
core's field dataset (measurement.dataset): an item as a Record and back, the scene's quality
rules, the list's filter and sort order, and each measurement's 3-D polyline in the collection
"UW Measurements" (in the left camera's frame "UW Left Frame" when the rig is built)."""

import hashlib
import json
import math
import uuid

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon.measurement.dataset import QualityRules, Record
from .names import LEFT_FRAME, MEASUREMENTS
from .rig_store import stored_rig_text

SORT_KEYS = {  # the list's "Sort By" choices: item -> key (unknown values last)
    'LABEL': lambda it: it.label.lower(),
    'VALUE': lambda it: it.value_mm,
    'SIGMA': lambda it: it.sigma_mm if it.sigma_mm > 0 else math.inf,
    'RANGE': lambda it: it.range_m,
    'SPECIES': lambda it: it.species.lower(),
}


def rig_digest(scene) -> str:
    text = stored_rig_text(scene)
    return hashlib.sha1(text.as_string().encode()).hexdigest() if text else ""


def rules_of(scene) -> QualityRules:
    """The scene's quality rules (Measure panel)."""
    s = scene.uw_stereo
    return QualityRules(max_sigma_pct=s.max_sigma_pct, max_range_m=s.max_range_m, max_gap_mm=s.max_gap_mm,
                        max_obliquity_deg=s.max_obliquity_deg, max_reprojection_px=s.max_reprojection_px)


def on_model(item) -> bool:
    """Measured on a mesh's vertices (no images, no rays)."""
    return not item.left_image and item.source not in ("", "clicks", "detections")


def record_of(item) -> Record:
    """The item as a field-dataset record (values Blender keeps as 0 or -1 for 'not known' are NaN)."""
    known = (lambda v: v if v > 0 else math.nan)
    pixels = json.loads(item.pixels_json or "[]")
    model = on_model(item)
    return Record(label=item.label, kind=item.kind.lower(), value_mm=math.nan if item.kind == 'COUNT' else item.value_mm,
                  points_m=np.array(json.loads(item.points_json or "[]"), dtype=float),
                  pixels=np.array(pixels, dtype=float).reshape(-1, 4), sigma_mm=known(item.sigma_mm),
                  sigma_pixels_mm=known(item.sigma_pixels_mm), sigma_calibration_mm=known(item.sigma_calibration_mm),
                  range_m=item.range_m, gap_mm=math.nan if model else item.gap_mm,
                  reprojection_px=math.nan if model else item.reprojection_px, uid=item.uid, set=item.set_name,
                  pair=item.pair, left_image=item.left_image, right_image=item.right_image, frame=item.frame,
                  time_s=item.time_s if item.time_s >= 0 else math.nan, number=item.number, species=item.species,
                  comment=item.comment, source=item.source, warnings=item.warnings)


def failures(scene, item) -> list[str]:
    """The scene's quality rules the item fails (empty: it passes, or it has no points to judge)."""
    try:
        return rules_of(scene).failures(record_of(item))
    except ValueError:  # an item without points (an old file): nothing to judge
        return []


def store_record(scene, r: Record, *, rig_digest_value: str | None = None):
    """A new list item from ``r`` (its uid kept unless the list holds it already), its polyline
    shown; returns the item."""
    s = scene.uw_stereo
    taken = {it.uid for it in s.measurements}
    item = s.measurements.add()
    item.uid = r.uid if r.uid and r.uid not in taken else uuid.uuid4().hex
    item.label, item.kind, item.source = r.label, r.kind.upper(), r.source
    item.set_name, item.pair, item.left_image, item.right_image = r.set, r.pair, r.left_image, r.right_image
    item.frame, item.time_s = r.frame, r.time_s if math.isfinite(r.time_s) else -1.0
    item.number, item.species, item.comment, item.warnings = r.number, r.species, r.comment, r.warnings
    item.pixels_json, item.points_json = json.dumps(r.pixels.tolist()), json.dumps(r.points_m.tolist())
    unknown = (lambda v, none: v if math.isfinite(v) else none)
    item.value_mm = unknown(r.value_mm, 0.0)
    item.sigma_mm, item.sigma_pixels_mm = unknown(r.sigma_mm, 0.0), unknown(r.sigma_pixels_mm, 0.0)
    item.sigma_calibration_mm = unknown(r.sigma_calibration_mm, -1.0)
    item.range_m, item.gap_mm, item.reprojection_px = r.range_m, unknown(r.gap_mm, 0.0), unknown(r.reprojection_px, 0.0)
    item.rig_digest = rig_digest(scene) if rig_digest_value is None else rig_digest_value
    s.active_measurement = len(s.measurements) - 1
    show_measurement(item, r.points_m)
    return item


def show_measurement(item, points: np.ndarray) -> None:
    """The measurement as a polyline object in the collection MEASUREMENTS, in the left camera's frame."""
    coll = bpy.data.collections.get(MEASUREMENTS)
    if coll is None:
        coll = bpy.data.collections.new(MEASUREMENTS)
        bpy.context.scene.collection.children.link(coll)
    mesh = bpy.data.meshes.new(item.label)
    mesh.from_pydata([tuple(map(float, p)) for p in points], [(i, i + 1) for i in range(len(points) - 1)], [])
    obj = bpy.data.objects.new(item.label, mesh)
    coll.objects.link(obj)
    frame = bpy.data.objects.get(LEFT_FRAME)
    if frame is not None:
        obj.parent = frame
        obj.matrix_parent_inverse = Matrix.Identity(4)
    obj["uw_stereo_measurement"] = item.uid


def list_order(scene, items, *, name: str = "", kind: str = 'ALL', failing_only: bool = False,
               sort_by: str = 'ORDER', reverse: bool = False) -> tuple[list[bool], list[int]]:
    """The measurement list as shown: (shown per item, the items' indices in display order) for a
    label filter ``name`` (case-insensitive, '*' wildcards), a ``kind`` ('ALL' or an item kind),
    only the items failing the scene's quality rules, and ``sort_by`` 'ORDER' or a SORT_KEYS key."""
    import fnmatch

    pattern = f"*{name.lower()}*" if name and "*" not in name else name.lower()
    shown = [(not pattern or fnmatch.fnmatchcase(it.label.lower(), pattern))
             and (kind == 'ALL' or it.kind == kind) and (not failing_only or bool(failures(scene, it)))
             for it in items]
    order = list(range(len(items)))
    if sort_by != 'ORDER':
        key = SORT_KEYS[sort_by]
        order.sort(key=lambda i: key(items[i]), reverse=reverse)
    elif reverse:
        order.reverse()
    return shown, order
