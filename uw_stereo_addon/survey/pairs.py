"""One survey pair's work, a pure function over files that a Dask worker runs: the dense surface
(``pairs/<set>/<stem>.ply``, metres, the pair's left camera frame) and the measurements of its
detections, then ``pairs/<set>/<stem>.json`` (its summary and measurement records), written last
and atomically: a pair whose JSON exists is finished, whatever happened after.

Nothing depends on which worker runs a pair or when: the outputs are the same bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from .folder import PairTask

_MAPS: dict = {}  # one rectification and its maps per rig and range, kept by each worker process


def pair_outputs(out, task: PairTask) -> tuple[Path, Path]:
    """(surface PLY, summary JSON) of ``task`` under the survey's output folder ``out``."""
    folder = Path(out) / "pairs" / task.set
    return folder / f"{task.stem}.ply", folder / f"{task.stem}.json"


def is_done(out, task: PairTask) -> bool:
    """Finished: its summary JSON exists and holds no error (a failed pair is tried again)."""
    path = pair_outputs(out, task)[1]
    try:
        return "error" not in json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False


def process_pair(task: PairTask, out) -> dict:
    """Run ``task`` into ``out`` (the survey's output folder); returns its summary (as written to
    its JSON). A pair that cannot be reconstructed or measured is a summary with its ``error``,
    not an exception: one bad pair does not stop a survey."""
    from ..geometry.rig import StereoRig
    from ..imaging.imagesets import load_grey, single_pair
    from ..io.files import atomic_write_text, prepare_output_folder
    from ..project.config import DEFAULT_PIXEL_SIGMA_PX
    from ..project.results import measure_clicks, records
    from ..project.seeds import clicked_in_pair
    from ..reconstruction.dense import reconstruct_pair, write_surface

    import cv2

    cv2.setNumThreads(1)  # one core per worker: the cluster's workers, not OpenCV's threads, use the cores
    ply, summary_path = pair_outputs(out, task)
    prepare_output_folder(ply.parent)
    summary = {"set": task.set, "pair": task.pair, "stem": task.stem, "left": task.left, "right": task.right}
    try:
        rig = StereoRig.from_dict(json.loads(task.rig_json))
        rectification, maps = _maps(task, rig)
        left, right = load_grey(task.left), load_grey(task.right)
        surface = reconstruct_pair(rectification, maps, left, right, step_px=task.step_px, refine=task.refine_surface,
                                   narrow=True)
        write_surface(ply, surface, overwrite=True)  # a killed run's leftover
        z = surface.points[:, 2]
        summary.update(points=len(surface.points), triangles=len(surface.faces), near_m=float(z.min()),
                       far_m=float(z.max()), gap_median_mm=float(np.median(surface.gap_m) * 1e3))
        clicked = clicked_in_pair(rig, task.set, task.pair, left, right, list(task.left_detections),
                                  list(task.right_detections), refine=task.refine)
        sigmas = dict(DEFAULT_PIXEL_SIGMA_PX, none=task.detector_sigma_px, match=task.detector_sigma_px)
        results = measure_clicks(rig, clicked, {task.set: single_pair(task.left, task.right)},
                                 pixel_sigma=sigmas) if clicked else []
        summary["measurements"] = [_record_dict(r) for r in records(results)]
    except UWStereoError as e:
        summary["error"] = str(e)
    atomic_write_text(summary_path, json.dumps(summary, indent=1, sort_keys=True) + "\n", overwrite=True)
    return summary


def _maps(task: PairTask, rig):
    from ..rectification.correction import rectify
    from ..rectification.images import StereoMaps

    key = (task.rig_json, tuple(task.range_m))
    if key not in _MAPS:
        _MAPS.clear()  # one survey at a time per worker: bounded memory
        rectification = rectify(rig, tuple(task.range_m))
        _MAPS[key] = (rectification, StereoMaps(rectification))
    return _MAPS[key]


def _record_dict(r) -> dict:
    """A dataset Record as JSON (NaN as null)."""
    out = {}
    for name, value in vars(r).items():
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, float) and not np.isfinite(value):
            value = None
        out[name] = value
    return out
