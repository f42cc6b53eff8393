"""Measurements of a project's clicks and their tables: each result in mm with its sigma (pixel
and calibration parts), range, ray gap, warnings, and the truth and baseline (a) where known.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geometry.rig import StereoRig
from ..imaging.imagesets import StereoSet, load_grey, read_stereo_set
from ..io.html import Text, Warnings, markdown_blocks, write_html
from ..measurement.clicks import check_clicks
from ..measurement.dataset import QualityRules, Record, dataset_columns
from ..measurement.measures import MeasurementError, measure_height, measure_polyline
from .clicks import Clicked, refine_clicks
from .config import CURVE_RANGE_M


@dataclass
class Result:
    """One measurement's outcome; value and sigmas in mm."""

    clicked: Clicked
    left: np.ndarray
    right: np.ndarray
    value_mm: float
    sigma_mm: float
    sigma_pixels_mm: float
    sigma_calibration_mm: float | None
    range_m: float
    gap_mm: float
    reprojection_px: float
    points_m: np.ndarray  # (N, 3) m, left camera frame: a length's polyline, a height's top and foot
    warnings: list
    true_mm: float | None = None
    pinhole_mm: float | None = None
    images: tuple = ("", "")  # the pair's left and right image files

    @property
    def error_mm(self) -> float | None:
        return None if self.true_mm is None else self.value_mm - self.true_mm


def measure(rig: StereoRig, left: np.ndarray, right: np.ndarray, kind: str, pixel_sigma) -> dict:
    """``pixel_sigma`` px (one or per point) -> {value_mm, sigma_mm, sigma_pixels_mm,
    sigma_calibration_mm (None without the rig's covariance), range_m, gap_mm, reprojection_px,
    points_m (a length's polyline; a height's top and foot)}. Heights are signed: positive on the
    cameras' side of the plane."""
    if kind == "length":
        m = measure_polyline(rig, left, right, pixel_sigma=pixel_sigma)
        value, sigma, s_px, s_cal, rng, points = (m.length_m, m.sigma_m, m.sigma_pixels_m, m.sigma_calibration_m,
                                                  float(np.mean(m.range_m)), m.points)
    else:
        m = measure_height(rig, left, right, pixel_sigma=pixel_sigma)
        value, sigma, s_px, s_cal, rng, points = (m.height_m, m.sigma_m, m.sigma_pixels_m, m.sigma_calibration_m,
                                                  float(np.linalg.norm(m.top)), np.array([m.top, m.foot]))
    return {"value_mm": value * 1e3, "sigma_mm": sigma * 1e3, "sigma_pixels_mm": s_px * 1e3,
            "sigma_calibration_mm": None if s_cal is None else s_cal * 1e3, "range_m": rng,
            "gap_mm": m.max_gap_m * 1e3, "reprojection_px": m.max_reprojection_px, "points_m": np.asarray(points)}


def measure_clicks(rig: StereoRig, clicked: list[Clicked], scenes: dict, *, pixel_sigma: dict,
                   truth: dict | None = None, pinhole_rig: StereoRig | None = None) -> list[Result]:
    """Refine, check and measure every clicked measurement on the ORIGINAL images of its set
    (``clicked`` passed :func:`check_clicked`); ``pixel_sigma`` {refine mode: px} gives each
    point's noise. ``scenes`` {set name: its folder, or the StereoSet itself}."""
    results, cache, sets = [], {}, {}
    for m in clicked:
        key = (m.set, m.pair)
        if key not in cache:
            if m.set not in sets:
                given = scenes[m.set]
                sets[m.set] = given if isinstance(given, StereoSet) else read_stereo_set(given)
            stereo_set = sets[m.set]
            k = stereo_set.names.index(m.pair)  # the caller ran check_clicked
            cache = {key: (load_grey(stereo_set.left_paths[k]), load_grey(stereo_set.right_paths[k]))}
            images = (str(stereo_set.left_paths[k]), str(stereo_set.right_paths[k]))
        sigmas = np.array([pixel_sigma[how] for how in m.refine])
        try:
            check_clicks(rig, np.array(m.left), np.array(m.right), max_curve_px=np.inf)  # inside the images
            left, right, warnings = refine_clicks(rig, m, *cache[key])
            warnings += check_clicks(rig, left, right, depth_range_m=CURVE_RANGE_M)
            measured = measure(rig, left, right, m.kind, sigmas)
        except MeasurementError as e:
            raise MeasurementError(f"{m.name} ({m.set}/{m.pair}): {e}") from None
        r = Result(m, left, right, warnings=warnings, images=images, **measured)
        if truth and m.name in truth:
            r.true_mm = float(truth[m.name]["value_mm"])
        if pinhole_rig is not None:
            try:
                r.pinhole_mm = measure(pinhole_rig, left, right, m.kind, sigmas)["value_mm"]
            except MeasurementError:  # the baseline cannot triangulate it: no comparison for this one
                r.warnings.append("baseline (a) cannot measure it")
        results.append(r)
    return results


def _fmt(v, spec=".2f", none="-"):
    return none if v is None else format(v, spec)


def results_table(results: list[Result], rules: QualityRules | None = None) -> str:
    """The measurements as a Markdown table (with the quality ``rules`` each fails), then summary
    lines per kind (where truth is known)."""
    rules = rules or QualityRules()
    lines = ["| measurement | range (m) | measured (mm) | sigma (mm) | true (mm) | error (mm) | error / sigma "
             "| pinhole (a) error (mm) | quality |", "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r, record in zip(results, records(results)):
        e = r.error_mm
        pin = None if r.pinhole_mm is None or r.true_mm is None else r.pinhole_mm - r.true_mm
        quality = "; ".join(rules.failures(record)) or "pass"
        lines.append(f"| {r.clicked.name} | {r.range_m:.2f} | {r.value_mm:.2f} | {r.sigma_mm:.2f} | {_fmt(r.true_mm)} "
                     f"| {_fmt(e, '+.2f')} | {_fmt(None if e is None else e / r.sigma_mm, '+.2f')} | {_fmt(pin, '+.2f')} "
                     f"| {quality} |")
    for kind in ("length", "height"):
        rs = [r for r in results if r.clicked.kind == kind and r.true_mm is not None]
        if not rs:
            continue
        e = np.array([r.error_mm for r in rs])
        z = e / np.array([r.sigma_mm for r in rs])
        lines.append("")
        if kind == "length":
            pct = np.abs(e) / np.array([r.true_mm for r in rs]) * 100
            pin = [abs(r.pinhole_mm - r.true_mm) / r.true_mm * 100 for r in rs if r.pinhole_mm is not None]
            lines.append(f"lengths: {len(rs)}, error mean abs {pct.mean():.3f} %, max {pct.max():.3f} %"
                         + (f" (pinhole (a): mean abs {np.mean(pin):.3f} %, max {np.max(pin):.3f} %)" if pin else "")
                         + f"; error / sigma spread {np.sqrt(np.mean(z**2)):.2f}")
        else:
            lines.append(f"heights: {len(rs)}, error mean abs {np.mean(np.abs(e)):.2f} mm, max {np.max(np.abs(e)):.2f} mm, "
                         f"{np.mean(np.abs(e) <= 0.5) * 100:.0f} % within 0.5 mm; error / sigma spread "
                         f"{np.sqrt(np.mean(z**2)):.2f}")
    return "\n".join(lines)


def records(results: list[Result]) -> list[Record]:
    """The results as field-dataset records (measurement.dataset)."""
    out = []
    for r in results:
        m = r.clicked
        out.append(Record(label=m.name, kind=m.kind, value_mm=r.value_mm, points_m=r.points_m,
                          pixels=np.column_stack([r.left, r.right]), sigma_mm=r.sigma_mm,
                          sigma_pixels_mm=r.sigma_pixels_mm,
                          sigma_calibration_mm=np.nan if r.sigma_calibration_mm is None else r.sigma_calibration_mm,
                          range_m=r.range_m, gap_mm=r.gap_mm, reprojection_px=r.reprojection_px, set=m.set,
                          pair=m.pair, left_image=r.images[0], right_image=r.images[1], source=m.source,
                          warnings="; ".join(r.warnings)))
    return out


def results_columns(results: list[Result], rules: QualityRules | None = None) -> dict:
    """The CSV columns of measurements.csv: the field dataset's (measurement.dataset.COLUMNS), then
    where any result has a true value, true_mm, error_mm and pinhole_a_mm (the baseline (a)'s value)."""
    columns = dataset_columns(records(results), rules or QualityRules())
    if any(r.true_mm is not None for r in results):
        nan = float("nan")
        columns["true_mm"] = np.array([nan if r.true_mm is None else r.true_mm for r in results])
        columns["error_mm"] = np.array([nan if r.true_mm is None else r.error_mm for r in results])
        columns["pinhole_a_mm"] = np.array([nan if r.pinhole_mm is None else r.pinhole_mm for r in results])
    return columns


def _calibration_lines(outcome, truth_rig: StereoRig | None) -> list[str]:
    r, a = outcome.refractive, outcome.air
    lines = [f"calibration: in air RMS {a.rms_stereo_px:.3f} px ({len(outcome.air_detections.stereo_views)} pairs), "
             f"underwater RMS {r.rms_px:.3f} px ({len(outcome.water_detections.stereo_views)} pairs)"]
    return lines + r.housing_lines(truth_rig) + [f"  warning: {w}" for w in r.warnings]



def write_run_html(path, title: str, lines: list[str], results: list[Result], calibration_dir, *,
                   rules: QualityRules | None = None, overwrite: bool = False) -> Path:
    """report.html of a run: the warnings (the calibration's and each measurement's), the summary
    lines, the measurements table (value, sigma, truth, error) and the calibration report's pictures
    from ``calibration_dir``, in one self-contained file."""
    from ..calibration.report import picture_blocks

    warnings = [ln.strip()[len("warning:"):].strip() for ln in lines if ln.strip().startswith("warning:")]
    warnings += [f"{r.clicked.name} ({r.clicked.set}/{r.clicked.pair}): {w}" for r in results for w in r.warnings]
    summary = [Text(ln.strip()) for ln in lines if not ln.strip().startswith("warning:")]
    sections = [("Warnings", [Warnings(warnings)])] if warnings else []
    sections += [("Summary", summary), ("Measurements", markdown_blocks(results_table(results, rules))),
                 ("Calibration pictures", picture_blocks(Path(calibration_dir)))]
    return write_html(path, title, sections, overwrite=overwrite)
