"""A volume prediction as files and tables: precision against range, a summary, the grid as CSV,
the prediction as JSON, and several rigs side by side.

Range curves: for each z of the grid (range along the left optical axis, m), the fraction of the
slice both cameras see and the median of every field over that overlap. Summary rows: the same at
chosen ranges.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from ..io.files import atomic_write_text, prepare_output_folder
from ..io.tables import write_table
from .precision import VolumePrediction

#: the field shown first: the worst orientation of the length, calibration included where known
HEADLINE = ("length_worst_total_mm", "length_worst_pixels_mm")


def headline(pred: VolumePrediction) -> str:
    """The name of the field that best says what a user gets (see :data:`HEADLINE`)."""
    return next(name for name in HEADLINE if name in pred.fields)


def range_curves(pred: VolumePrediction) -> dict:
    """{"z_m": [...], "overlap_fraction": [...], field: [median over the overlap at each z]} (NaN
    where the slice has no overlap)."""
    z = pred.grid.axes()[2]
    curves = {"z_m": z.tolist(), "overlap_fraction": pred.overlap.mean(axis=(0, 1)).tolist()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # slices without overlap stay NaN
        for name, values in pred.fields.items():
            if name != "length_orientations":
                curves[name] = np.nanmedian(values, axis=(0, 1)).tolist()
    return curves


def summary_rows(pred: VolumePrediction, ranges_m) -> list[dict]:
    """One row per range in ``ranges_m`` (m; the nearest grid slice): its z, overlap fraction and
    the median of each field over the overlap there."""
    curves = range_curves(pred)
    z = np.asarray(curves["z_m"])
    rows = []
    for r in ranges_m:
        k = int(np.argmin(np.abs(z - r)))
        rows.append({name: values[k] for name, values in curves.items()})
    return rows


def prediction_dict(pred: VolumePrediction, *, rig_name: str, ranges_m=(1.0, 2.0, 3.0)) -> dict:
    """What prediction.json holds: the settings, the grid, the range curves and the summary."""
    g = pred.grid
    return {"kind": "uw-stereo precision prediction", "schema_version": 1, "rig": rig_name,
            "units": {"lengths": "mm", "grid": "m, rig frame (left camera, OpenCV: x right, y down, z forward)",
                      "pinhole_error": "% of the length"},
            "pixel_sigma_px": pred.pixel_sigma, "length_mm": pred.length_m * 1e3,
            "orientations": pred.directions.tolist(),
            "grid": {"x_m": list(g.x_m), "y_m": list(g.y_m), "z_m": list(g.z_m), "shape": list(g.shape)},
            "overlap_fraction": float(pred.overlap.mean()), "headline": headline(pred),
            "range_curves": _finite(range_curves(pred)), "summary": _finite(summary_rows(pred, ranges_m))}


def _finite(obj):
    """NaN -> None, so the JSON is standard."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return None if isinstance(obj, float) and not np.isfinite(obj) else obj


def write_prediction(pred: VolumePrediction, out_dir, *, rig_name: str, ranges_m=(1.0, 2.0, 3.0),
                     plots: bool = True, overwrite: bool = False) -> list[Path]:
    """Write prediction.json, grid.csv (every grid point in the overlap: x_m, y_m, z_m and every
    field) and, with ``plots``, slices.png and range.png into ``out_dir``; returns the paths."""
    out = prepare_output_folder(out_dir)
    written = [atomic_write_text(out / "prediction.json",
                                 json.dumps(prediction_dict(pred, rig_name=rig_name, ranges_m=ranges_m), indent=1),
                                 overwrite=overwrite)]
    X = pred.grid.points()
    keep = pred.overlap.ravel()
    columns = {"x_m": X[keep, 0], "y_m": X[keep, 1], "z_m": X[keep, 2]}
    columns.update({name: values.ravel()[keep] for name, values in pred.fields.items()})
    written.append(write_table(out / "grid.csv", columns, overwrite=overwrite))
    if plots:
        from .plots import plot_range, plot_slices

        written.append(plot_slices(pred, out / "slices.png", title=rig_name, overwrite=overwrite))
        written.append(plot_range({rig_name: pred}, out / "range.png", overwrite=overwrite))
    return written


def comparison_rows(preds: dict, ranges_m=(1.0, 2.0, 3.0)) -> list[dict]:
    """Rows {rig, z_m, overlap_fraction, depth, lateral, length mean/worst, pinhole error} for
    several predictions {name: VolumePrediction} at the same ranges; fields a rig lacks are None."""
    names = ("depth_{}_mm", "lateral_{}_mm", "length_mean_{}_mm", "length_worst_{}_mm")
    rows = []
    for rig, pred in preds.items():
        share = "total" if "depth_total_mm" in pred.fields else "pixels"
        for row in summary_rows(pred, ranges_m):
            out = {"rig": rig, "z_m": row["z_m"], "overlap_fraction": row["overlap_fraction"]}
            for n in names:
                out[n.format("sigma")] = row.get(n.format(share))
            for n in ("pinhole_error_mean_pct", "pinhole_error_worst_pct"):
                out[n] = row.get(n)
            rows.append(_finite(out))
    return rows


def comparison_markdown(rows: list[dict]) -> str:
    """The comparison as a markdown table (mm; pinhole error in %)."""
    head = ("| rig | range (m) | overlap | depth sigma | lateral sigma | length sigma mean / worst | "
            "pinhole-absorbed error mean / worst (%) |\n|---|---:|---:|---:|---:|---|---|")

    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    lines = [head]
    for r in rows:
        lines.append(f"| {r['rig']} | {r['z_m']:.2f} | {r['overlap_fraction'] * 100:.0f} % | "
                     f"{f(r['depth_sigma_mm'])} | {f(r['lateral_sigma_mm'])} | "
                     f"{f(r['length_mean_sigma_mm'])} / {f(r['length_worst_sigma_mm'])} | "
                     f"{f(r['pinhole_error_mean_pct'], '{:+.3f}')} / {f(r['pinhole_error_worst_pct'], '{:+.3f}')} |")
    return "\n".join(lines) + "\n"
