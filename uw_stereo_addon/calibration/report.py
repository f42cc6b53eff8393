"""Calibration report: the statistics users compare (JSON + markdown) and two pictures per camera.

- per view reprojection error mean / sigma / max, px ([2] Table IV), per camera;
- every estimated parameter +- its standard deviation;
- baseline (a) (pinhole fitted underwater): its RMS and water/air focal ratio ([2] Table II);
- board reconstruction error ([2] Table V): each view's points triangulated with the calibrated
  rig, rigidly aligned to the known board, mean / max / min / sigma of the distances, mm, for the
  refractive rig and the baselines;
- ``coverage_<side>.png``: where the detected points lie in each image ([2]: poor coverage
  spoils a calibration); ``residuals_<side>.png``: the reprojection residuals as vectors (x 200).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import CalibrationError
from ..geometry.rig import StereoRig
from ..io.files import atomic_output_path, atomic_write_text
from ..reconstruction.triangulation import triangulate_midpoint

RESIDUAL_GAIN = 200.0


def residuals(rig: StereoRig, views) -> tuple[list, list]:
    """Per view, the left and right reprojection residuals (N, 2) px (detected minus projected),
    with the board pose re-estimated for this rig from the triangulated points, so that any rig
    (refractive or a baseline) can be compared on the same views."""
    out_l, out_r = [], []
    for view in views:
        X, _ = triangulate_midpoint(rig, view.left, view.right)
        R, t = _rigid_fit(view.object_points, X)
        Xb = view.object_points @ R.T + t
        out_l.append(view.left - rig.left.project(Xb).pixels)
        out_r.append(view.right - rig.right.project(rig.right_from_left(Xb)).pixels)
    return out_l, out_r


def reprojection_table(views, res_left, res_right) -> list[dict]:
    """Per view and camera: mean, sigma and max of the reprojection distance (px), from
    :func:`residuals`."""
    rows = []
    for view, rl, rr in zip(views, res_left, res_right):
        row = {"view": view.name}
        for side, r in (("left", rl), ("right", rr)):
            e = np.linalg.norm(r, axis=1)
            row[side] = {"mean_px": float(np.nanmean(e)), "sigma_px": float(np.nanstd(e)),
                         "max_px": float(np.nanmax(e))}
        rows.append(row)
    return rows


def _rigid_fit(A: np.ndarray, B: np.ndarray):
    """R, t minimising |R A + t - B| (Kabsch), points (N, 3)."""
    ok = np.all(np.isfinite(B), axis=1)
    if ok.sum() < 3:
        raise CalibrationError("a view could not be triangulated (fewer than 3 points): the rig does not fit it")
    a, b = A[ok], B[ok]
    ca, cb = a.mean(0), b.mean(0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cb - R @ ca


def board_reconstruction(rig: StereoRig, views) -> dict:
    """[2] Table V: distances (mm) between the known board points and the triangulated ones
    after a rigid alignment per view: mean, max, min, sigma, and the board scale error (%)."""
    errors, scale = [], []
    for view in views:
        X, _ = triangulate_midpoint(rig, view.left, view.right)
        R, t = _rigid_fit(view.object_points, X)
        errors.append(np.linalg.norm(view.object_points @ R.T + t - X, axis=1))
        known = np.linalg.norm(view.object_points - view.object_points.mean(0), axis=1).mean()
        found = np.linalg.norm(X - X.mean(0), axis=1).mean()
        scale.append((found / known - 1.0) * 100)
    e = np.concatenate(errors) * 1e3
    return {"mean_mm": float(e.mean()), "max_mm": float(e.max()), "min_mm": float(e.min()),
            "sigma_mm": float(e.std()), "scale_error_mean_pct": float(np.mean(scale)),
            "scale_error_max_pct": float(np.max(np.abs(scale)))}


def _picture(image_size, points_by_view, residuals=None, path=None):
    import cv2

    w, h = image_size
    img = np.full((h, w, 3), 255, np.uint8)
    colours = [(200, 80, 0), (0, 140, 0), (0, 0, 200), (160, 0, 160), (0, 160, 160), (120, 120, 0)]
    for k, pts in enumerate(points_by_view):
        c = colours[k % len(colours)]
        for j, (x, y) in enumerate(pts):
            cv2.circle(img, (int(round(x)), int(round(y))), max(2, w // 400), c, -1)
            if residuals is not None:
                d = residuals[k][j] * RESIDUAL_GAIN
                cv2.line(img, (int(round(x)), int(round(y))), (int(round(x + d[0])), int(round(y + d[1]))), c, 1)
    with atomic_output_path(path, overwrite=True) as tmp:
        cv2.imwrite(str(tmp), img)


def write_report(out_dir, *, refractive, air, baseline, views, image_size, facts, statuses=None,
                 selfcal=None, overwrite: bool = False) -> dict:
    """Write report.json, report.md, coverage_*.png and residuals_*.png into ``out_dir``; returns
    the report dict. ``refractive``: RefractiveCalibration; ``air``: AirCalibration; ``baseline``:
    PinholeBaseline or None (fewer than 3 views); ``views``: the underwater stereo views;
    ``statuses``: {set name: [ImageStatus, ...]}, the detection status of every image; ``selfcal``:
    SelfCalibration (baseline (c)) or None."""
    out = Path(out_dir)
    res_l, res_r = residuals(refractive.rig, views)
    rigs = {"refractive": refractive.rig, "in air unchanged (b)": air.rig()}
    if baseline is not None:
        rigs["pinhole underwater (a)"] = baseline.rig
    if selfcal is not None:
        rigs["self-calibration (c)"] = selfcal.rig
    report = {
        "schema_version": 1,
        "kind": "uw_stereo.calibration_report",
        "in_air": {"rms_px": {"left": air.rms_left_px, "right": air.rms_right_px, "stereo": air.rms_stereo_px},
                   "baseline_mm": air.baseline_m * 1e3, "sigma_left": air.std_left, "sigma_right": air.std_right},
        "underwater": {"rms_px": refractive.rms_px, "iterations": refractive.iterations,
                       "parameters": {k: {"value": v, "sigma": s} for k, (v, s) in refractive.parameters.items()},
                       "correlations": {f"{a} / {b}": c for (a, b), c in refractive.correlations.items()},
                       "warnings": list(refractive.warnings),
                       "housing_facts": [vars(f) for f in facts]},
        "baseline_pinhole": None if baseline is None else {
            "rms_px": {"left": baseline.rms_left_px, "right": baseline.rms_right_px, "stereo": baseline.rms_stereo_px},
            "water_air_focal_ratio": list(baseline.focal_ratio)},
        "baseline_selfcal": None if selfcal is None else {
            "rms_px": selfcal.rms_px, "pairs_used": selfcal.pairs_used, "points": selfcal.points,
            "parameters": selfcal.parameters, "baseline_mm": selfcal.rig.baseline_m * 1e3},
        "per_view": reprojection_table(views, res_l, res_r),
        "board_reconstruction": {name: board_reconstruction(rig, views) for name, rig in rigs.items()},
        "detections": {name: [vars(s) for s in items] for name, items in (statuses or {}).items()},
    }
    atomic_write_text(out / "report.json", json.dumps(report, indent=1, allow_nan=False) + "\n", overwrite=overwrite)
    atomic_write_text(out / "report.md", _markdown(report), overwrite=overwrite)
    for side, res in (("left", res_l), ("right", res_r)):
        pts = [getattr(v, side) for v in views]
        _picture(image_size, pts, path=out / f"coverage_{side}.png")
        _picture(image_size, pts, res, out / f"residuals_{side}.png")
    return report


def _markdown(r: dict) -> str:
    lines = ["# Calibration report", "",
             f"In air: RMS left {r['in_air']['rms_px']['left']:.3f} px, right {r['in_air']['rms_px']['right']:.3f} px, "
             f"stereo {r['in_air']['rms_px']['stereo']:.3f} px; baseline {r['in_air']['baseline_mm']:.2f} mm.", "",
             f"Underwater (refractive): RMS {r['underwater']['rms_px']:.3f} px after "
             f"{r['underwater']['iterations']} iterations.", "",
             "| parameter | value | sigma |", "|---|---:|---:|"]
    for name, p in r["underwater"]["parameters"].items():
        v, s = p["value"], p["sigma"]
        if isinstance(v, list):
            lines.append(f"| {name} | {', '.join(f'{x:.5f}' for x in v)} | |")
        elif name.endswith("_m"):
            lines.append(f"| {name[:-2]} (mm) | {v * 1e3:.2f} | {s * 1e3:.2f} |")
        else:
            lines.append(f"| {name} | {v:.4f} | {s:.4f} |")
    if r["baseline_pinhole"] is not None:
        ratio = r["baseline_pinhole"]["water_air_focal_ratio"]
        lines += ["", f"Baseline (a), pinhole fitted underwater: RMS stereo "
                      f"{r['baseline_pinhole']['rms_px']['stereo']:.3f} px, water/air focal ratio {ratio[0]:.4f} "
                      f"(left), {ratio[1]:.4f} (right)."]
    if r.get("baseline_selfcal") is not None:
        c = r["baseline_selfcal"]
        lines += ["", f"Baseline (c), self-calibration from scene features with the known baseline "
                      f"{c['baseline_mm']:.1f} mm: {c['pairs_used']} pairs, {c['points']} scene points, RMS "
                      f"{c['rms_px']:.3f} px; f {c['parameters']['left.f']:.1f} / {c['parameters']['right.f']:.1f} px, "
                      f"k1 {c['parameters']['left.k1']:.4f} / {c['parameters']['right.k1']:.4f} (left / right)."]
    lines += ["",
              "Board reconstruction (known vs triangulated points, after a rigid fit per view):", "",
              "| calibration | mean (mm) | max (mm) | min (mm) | sigma (mm) | scale error mean / max (%) |",
              "|---|---:|---:|---:|---:|---:|"]
    for name, b in r["board_reconstruction"].items():
        lines.append(f"| {name} | {b['mean_mm']:.3f} | {b['max_mm']:.3f} | {b['min_mm']:.3f} | {b['sigma_mm']:.3f} "
                     f"| {b['scale_error_mean_pct']:.3f} / {b['scale_error_max_pct']:.3f} |")
    lines += ["", "Per view reprojection error (px), refractive rig:", "",
              "| view | left mean | left sigma | left max | right mean | right sigma | right max |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for row in r["per_view"]:
        a, b = row["left"], row["right"]
        lines.append(f"| {row['view']} | {a['mean_px']:.3f} | {a['sigma_px']:.3f} | {a['max_px']:.3f} "
                     f"| {b['mean_px']:.3f} | {b['sigma_px']:.3f} | {b['max_px']:.3f} |")
    if r["underwater"]["warnings"]:
        lines += ["", "Warnings:", ""] + [f"- {w}" for w in r["underwater"]["warnings"]]
    return "\n".join(lines) + "\n"
