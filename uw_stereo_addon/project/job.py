"""A uw-stereo project folder and the main job on it: calibrate (in air, underwater), correct the
scene sets, refine and triangulate the user's clicks, measure, and tabulate (against ground truth
where the project has it).

A project folder holds ``project.json`` (docs/file-formats.md), its stereo sets (folders with left/
and right/), ``clicks.csv`` (the points a user marked for each measurement) and optionally
``truth.json`` (true values, for synthetic projects). The CLI (``python -m uw_stereo_addon run``)
and the Blender batch script (scripts/uw_job.py) call :func:`run_project`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..geometry.rig import StereoRig
from ..imaging.imagesets import load_grey, output_stems, read_stereo_set
from ..io.files import atomic_write_text, check_output_folder, folder_transaction, prepare_output_folder
from ..io.tables import write_table
from .clicks import check_clicked, read_clicks
from .config import Project, ProjectError, read_truth
from .results import _calibration_lines, measure_clicks, results_columns, results_table, write_run_html


def run_project(project: Project, out, *, overwrite: bool = False, processes: int = 2, progress=print) -> dict:
    """The main job: writes ``out``/calibration/ (rig.json, report), ``out``/rectified/<set>/,
    ``out``/measurements.csv, ``out``/surfaces/<set>/<pair>.ply, ``out``/summary.md and
    ``out``/report.html (the summary, warnings and calibration pictures in one file); returns
    {"outcome", "results", "table", "correction", "surfaces"}. ``progress(str)`` hears each step.
    The folder is written as one step (io.files.folder_transaction): an error, an interrupt or a
    kill leaves the earlier outputs (replaced only with ``overwrite``) or none, never a mix."""
    out = Path(out)
    check_output_folder(out, overwrite, "run")
    clicked = read_clicks(project.clicks, project.scenes) if project.clicks else []
    check_clicked(clicked, project.scenes)  # before the minutes of calibration
    for folder in project.scenes.values():  # and outputs that could not all be written
        output_stems(read_stereo_set(folder))
    truth = read_truth(project.truth)
    try:
        truth_rig = StereoRig.from_dict(truth["rig"]) if truth and "rig" in truth else None
    except UWStereoError as e:
        raise ProjectError(f"{project.truth}: rig: {e}") from None
    air_set, water_set = read_stereo_set(project.air), read_stereo_set(project.water)
    with folder_transaction(out, overwrite=overwrite, job="run") as work:  # all of it, or the earlier outputs
        result = _run(project, work, air_set, water_set, clicked, truth, truth_rig, processes, progress)
    for s in result["surfaces"]:  # where they are now
        s["path"] = str(out / Path(s["path"]).relative_to(work))
    return result


def _run(project: Project, out: Path, air_set, water_set, clicked, truth, truth_rig, processes, progress) -> dict:
    """run_project's work, into the new folder ``out``."""
    from ..calibration.pipeline import calibrate_sets, write_outcome
    from ..imaging.targets import parse_target
    from ..rectification.images import correct_set

    progress(f"calibrating: {len(air_set)} pairs in air, {len(water_set)} underwater, target {project.target}")
    outcome = calibrate_sets(air_set, water_set, parse_target(project.target), project.facts, processes=processes,
                             air_housings=project.air_housings, shared_interface=project.shared_interface)
    write_outcome(outcome, out / "calibration", project.facts)
    rig = outcome.refractive.rig
    lines = _calibration_lines(outcome, truth_rig)
    correction = {}
    for name, folder in project.scenes.items():
        progress(f"correcting {name}: rectified images for {project.range_m[0]:g}-{project.range_m[1]:g} m")
        correction[name] = correct_set(rig, read_stereo_set(folder), out / "rectified" / name,
                                       depth_range_m=project.range_m)
        res = correction[name]["residual_px"]
        lines.append(f"correction {name}: {len(correction[name]['pairs_written'])} pairs rectified, residual max "
                     f"{res['left']['max_px']:.2f} / {res['right']['max_px']:.2f} px (left / right)")
    progress(f"measuring: {len(clicked)} clicked measurements")
    results = measure_clicks(rig, clicked, project.scenes, pixel_sigma=project.pixel_sigma_px,
                             truth=truth["measurements"] if truth else None,
                             pinhole_rig=outcome.baseline.rig if outcome.baseline else None)
    write_table(out / "measurements.csv", results_columns(results, project.quality))  # (header only: none)
    surfaces = []
    for name, depth_range in project.surfaces.items():
        progress(f"reconstructing {name}: dense surfaces at {depth_range[0]:g}-{depth_range[1]:g} m")
        surfaces += reconstruct_set(rig, name, read_stereo_set(project.scenes[name]), out / "surfaces" / name,
                                    depth_range)
    lines += [f"surface {s['set']}/{s['pair']}: {s['points']} points, {s['triangles']} triangles at "
              f"{s['near_m']:.2f}-{s['far_m']:.2f} m, ray gap median {s['gap_median_mm']:.2f} mm"
              + (f", sigma median {s['sigma_median_mm']:.2f} mm" if s["sigma_median_mm"] is not None else "")
              + f", rectified for {s['rectified_for_m'][0]:.2f}-{s['rectified_for_m'][1]:.2f} m (rows "
              f"{s['vertical_residual_px']:.3f} px apart)" for s in surfaces]
    table = "\n".join(lines) + "\n\n" + results_table(results, project.quality)
    atomic_write_text(out / "summary.md", f"# {project.name}\n\n{table}\n")
    write_run_html(out / "report.html", project.name, lines, results, out / "calibration", rules=project.quality)
    return {"outcome": outcome, "results": results, "table": table, "correction": correction, "surfaces": surfaces}


def reconstruct_set(rig: StereoRig, set_name: str, stereo_set, out: Path, depth_range, *,
                    overwrite: bool = False) -> list[dict]:
    """The dense surface of every pair of ``stereo_set`` as ``out``/<pair>.ply, each rectified for its
    own distance range and refined (reconstruction/dense.py); one summary per pair."""
    from ..reconstruction.dense import reconstruct_adaptive, vertical_residual_px, write_surface
    from ..rectification.correction import rectify
    from ..rectification.images import StereoMaps

    rectification = rectify(rig, depth_range)
    maps = StereoMaps(rectification)
    prepare_output_folder(out)
    summaries = []
    stems = output_stems(stereo_set)
    for name, stem, left, right in zip(stereo_set.names, stems, stereo_set.left_paths, stereo_set.right_paths):
        try:
            s, own = reconstruct_adaptive(rig, load_grey(left), load_grey(right), depth_range,
                                          first=(rectification, maps))
        except UWStereoError as e:
            raise ProjectError(f"surface {set_name}/{name}: {e}") from None
        path = write_surface(out / (stem + ".ply"), s, overwrite=overwrite)
        sigma = s.sigma_median_m()
        summaries.append({"set": set_name, "pair": name, "path": str(path), "points": len(s.points),
                          "triangles": len(s.faces), "near_m": float(s.points[:, 2].min()),
                          "far_m": float(s.points[:, 2].max()), "gap_median_mm": float(np.median(s.gap_m) * 1e3),
                          "rectified_for_m": list(own.depth_range_m),
                          "vertical_residual_px": float(np.median(vertical_residual_px(own, s.points))),
                          "sigma_median_mm": None if sigma is None else sigma * 1e3})
    return summaries
