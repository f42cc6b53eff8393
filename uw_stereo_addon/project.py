"""A uw-stereo project folder and the main job on it: calibrate (in air, underwater), correct the
scene sets, refine and triangulate the user's clicks, measure, and tabulate (against ground truth
where the project has it).

A project folder holds ``project.json`` (docs/file-formats.md), its stereo sets (folders with left/
and right/), ``clicks.csv`` (the points a user marked for each measurement) and optionally
``truth.json`` (true values, for synthetic projects). The CLI (``python -m uw_stereo_addon run``)
and the Blender batch script (scripts/uw_job.py) call :func:`run_project`.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .calibration.refractive import HousingFacts
from .errors import UWStereoError
from .files import atomic_write_text
from .housing import water_index
from .imagesets import load_grey, read_stereo_set
from .measurement import (MeasurementError, check_clicks, epipolar_curve, measure_height, measure_polyline,
                          refine_along_curve, refine_saddle)
from .photometric import refine_height
from .rig import StereoRig
from .tables import write_table

PROJECT_FILE = "project.json"
CLICK_COLUMNS = ("set", "pair", "measurement", "kind", "point", "refine", "x_left", "y_left", "x_right", "y_right")
REFINE = ("none", "corner", "match", "plane", "top")
#: localisation noise (px) of a point as clicked, refined onto a checker corner, matched along the
#: curve, fitted on the base plane, fitted as a specimen's top (photometric.refine_height; the last
#: two such that the standardised height errors of benchmarks/measurement.py spread near 1)
DEFAULT_PIXEL_SIGMA_PX = {"none": 0.3, "corner": 0.03, "match": 0.15, "plane": 0.03, "top": 0.03}
CURVE_RANGE_M = (0.1, 30.0)
MIN_MATCH_SCORE = 0.7


class ProjectError(UWStereoError, ValueError):
    """A project folder or one of its files that cannot be used as it is."""


@dataclass(frozen=True)
class Project:
    """What ``project.json`` says, with paths resolved against the project folder."""

    folder: Path
    name: str
    target: str
    air: Path
    water: Path
    scenes: dict  # set name -> folder
    facts: tuple  # (HousingFacts left, right)
    range_m: tuple
    clicks: Path | None
    pixel_sigma_px: dict  # refine mode -> localisation sigma of a point refined so (px)
    truth: Path | None
    surfaces: dict = field(default_factory=dict)  # scene set -> (near, far) m: dense surfaces of its pairs


def _get(d: dict, key: str, where: str, kind=None):
    """d[key], which must exist (and be of ``kind`` when given)."""
    if not isinstance(d, dict) or key not in d:
        raise ProjectError(f"{where}: no '{key}'")
    if kind is not None and not isinstance(d[key], kind):
        raise ProjectError(f"{where}: '{key}' must be {'an object' if kind is dict else 'a text' if kind is str else 'a list'}"
                           f", got {d[key]!r}")
    return d[key]


def _number(value, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ProjectError(f"{where}: expected a number, got {value!r}") from None
    if not np.isfinite(v):
        raise ProjectError(f"{where}: expected a finite number, got {value!r}")
    return v


def _range(value, where: str) -> tuple[float, float]:
    """[near, far] m with 0 < near < far."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ProjectError(f"{where}: expected [near m, far m], got {value!r}")
    near, far = (_number(v, where) for v in value)
    if not 0 < near < far:
        raise ProjectError(f"{where}: need 0 < near < far, got {[near, far]}")
    return near, far


def load_project(folder) -> Project:
    """Read and check ``folder/project.json``; a ProjectError says what is missing or wrong."""
    folder = Path(folder)
    path = folder / PROJECT_FILE
    if not path.is_file():
        raise ProjectError(f"{folder}: not a uw-stereo project (no {PROJECT_FILE} in it)")
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ProjectError(f"{path}: cannot read it ({e})") from None
    where = str(path)
    if not isinstance(d, dict):
        raise ProjectError(f"{where}: expected an object with the project's settings")
    sets = _get(d, "sets", where, dict)
    scenes = sets.get("scenes", [])
    if not isinstance(scenes, list) or not all(isinstance(n, str) and n for n in scenes):
        raise ProjectError(f"{where}: sets: 'scenes' must be a list of folder names, got {scenes!r}")
    water = d.get("water", {})
    if not isinstance(water, dict):
        raise ProjectError(f"{where}: 'water' must be an object (n_water, or temperature_c, salinity_psu, "
                           f"wavelength_nm)")
    if "n_water" in water:
        n_water = _number(water["n_water"], f"{where}: water: n_water")
    else:
        n_water = water_index(*(_number(water.get(k, v), f"{where}: water: {k}") for k, v in
                                (("temperature_c", 15.0), ("salinity_psu", 35.0), ("wavelength_nm", 550.0))))
    facts = []
    housings = _get(d, "housings", where, dict)
    for side in ("left", "right"):
        h, at = _get(housings, side, f"{where}: housings", dict), f"{where}: housings: {side}"
        facts.append(HousingFacts(glass_thickness_m=_number(_get(h, "glass_thickness_mm", at), at) * 1e-3,
                                  n_glass=_number(_get(h, "n_glass", at), at), n_water=n_water,
                                  initial_distance_m=_number(h.get("port_distance_guess_mm", 30.0), at) * 1e-3))
    near, far = _range(d.get("working_range_m", [0.5, 4.0]), f"{where}: working_range_m")
    clicks, truth = d.get("clicks"), d.get("truth")
    for key, value in (("clicks", clicks), ("truth", truth), ("name", d.get("name", ""))):
        if not isinstance(value, (str, type(None))):
            raise ProjectError(f"{where}: '{key}' must be a file name, got {value!r}")
    return Project(folder=folder, name=d.get("name") or folder.name, target=_get(d, "target", where, str),
                   air=folder / _get(sets, "air", f"{where}: sets", str),
                   water=folder / _get(sets, "water", f"{where}: sets", str),
                   scenes={name: folder / name for name in scenes}, facts=tuple(facts),
                   range_m=(near, far), clicks=folder / clicks if clicks else None,
                   pixel_sigma_px=_pixel_sigmas(d.get("pixel_sigma_px", {}), where),
                   truth=folder / truth if truth else None, surfaces=_surfaces(d.get("surfaces", {}), scenes, where))


def _surfaces(given, scenes: list, where: str) -> dict:
    """{scene set: (near, far)} of the sets to reconstruct densely."""
    if not isinstance(given, dict):
        raise ProjectError(f"{where}: surfaces must be {{scene set: [near m, far m]}}")
    out = {}
    for name, rng in given.items():
        if name not in scenes:
            raise ProjectError(f"{where}: surfaces: '{name}' is not one of the scene sets")
        out[name] = _range(rng, f"{where}: surfaces: {name}")
    return out


def _pixel_sigmas(given, where: str) -> dict:
    """{refine mode: px}: the defaults, updated by the project's values (a number: for every mode)."""
    sigmas = dict(DEFAULT_PIXEL_SIGMA_PX)
    if isinstance(given, (int, float)):
        given = {mode: given for mode in REFINE}
    if not isinstance(given, dict) or any(k not in REFINE for k in given):
        raise ProjectError(f"{where}: pixel_sigma_px must be a number or {{mode: px}} with modes {', '.join(REFINE)}")
    sigmas.update({k: _number(v, f"{where}: pixel_sigma_px: {k}") for k, v in given.items()})
    if not all(0 < v < 100 for v in sigmas.values()):
        raise ProjectError(f"{where}: pixel_sigma_px values must be positive pixels, got {given}")
    return sigmas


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


def read_clicks(path, scenes: dict) -> list[Clicked]:
    """The measurements of a clicks CSV (columns :data:`CLICK_COLUMNS`), in file order."""
    path = Path(path)
    try:
        rows = list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8-sig"))))
    except (OSError, UnicodeDecodeError) as e:
        raise ProjectError(f"{path}: cannot read it ({e})") from None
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
    names = {}
    for m in clicked:
        if m.set not in names:
            names[m.set] = set(read_stereo_set(scenes[m.set]).names)
        if m.pair not in names[m.set]:
            raise ProjectError(f"clicks: {m.name}: set {m.set} has no pair {m.pair}")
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
    warnings = []
    for k, how in enumerate(m.refine):
        if how == "corner":
            for side, q, image in (("left", left, left_image), ("right", right, right_image)):
                try:
                    q[k] = refine_saddle(image, q[k])
                except MeasurementError as e:
                    raise MeasurementError(f"{m.name}, {m.points[k]}, {side} image: {e}") from None
        elif how == "match":
            curve = epipolar_curve(rig, left[k], CURVE_RANGE_M)
            right[k], score = refine_along_curve(left_image, right_image, left[k], curve, right[k])
            if score < MIN_MATCH_SCORE:
                warnings.append(f"{m.points[k]}: the best match along the curve correlates only {score:.2f}")
    if "plane" in m.refine or "top" in m.refine:
        left, right, fitted = refine_height(rig, left_image, right_image, left, right,
                                            plane_points=[how == "plane" for how in m.refine[1:]],
                                            top=m.refine[0] == "top")
        warnings += fitted
    return left, right, warnings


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
    warnings: list
    true_mm: float | None = None
    pinhole_mm: float | None = None

    @property
    def error_mm(self) -> float | None:
        return None if self.true_mm is None else self.value_mm - self.true_mm


def measure(rig: StereoRig, left: np.ndarray, right: np.ndarray, kind: str, pixel_sigma):
    """``pixel_sigma`` px (one or per point) -> (value mm, sigma mm, pixel part mm, calibration part
    mm or None, range m, gap mm). Heights are signed: positive on the cameras' side of the plane."""
    if kind == "length":
        m = measure_polyline(rig, left, right, pixel_sigma=pixel_sigma)
        return (m.length_m * 1e3, m.sigma_m * 1e3, m.sigma_pixels_m * 1e3,
                None if m.sigma_calibration_m is None else m.sigma_calibration_m * 1e3,
                float(np.mean(m.range_m)), m.max_gap_m * 1e3)
    h = measure_height(rig, left, right, pixel_sigma=pixel_sigma)
    return (h.height_m * 1e3, h.sigma_m * 1e3, h.sigma_pixels_m * 1e3,
            None if h.sigma_calibration_m is None else h.sigma_calibration_m * 1e3,
            float(np.linalg.norm(h.top)), h.max_gap_m * 1e3)


def measure_clicks(rig: StereoRig, clicked: list[Clicked], scenes: dict, *, pixel_sigma: dict,
                   truth: dict | None = None, pinhole_rig: StereoRig | None = None) -> list[Result]:
    """Refine, check and measure every clicked measurement on the ORIGINAL images of its set
    (``clicked`` passed :func:`check_clicked`); ``pixel_sigma`` {refine mode: px} gives each
    point's noise."""
    results, cache, sets = [], {}, {}
    for m in clicked:
        key = (m.set, m.pair)
        if key not in cache:
            if m.set not in sets:
                sets[m.set] = read_stereo_set(scenes[m.set])
            stereo_set = sets[m.set]
            k = stereo_set.names.index(m.pair)  # the caller ran check_clicked
            cache = {key: (load_grey(stereo_set.left_paths[k]), load_grey(stereo_set.right_paths[k]))}
        sigmas = np.array([pixel_sigma[how] for how in m.refine])
        try:
            check_clicks(rig, np.array(m.left), np.array(m.right), max_curve_px=np.inf)  # inside the images
            left, right, warnings = refine_clicks(rig, m, *cache[key])
            warnings += check_clicks(rig, left, right, depth_range_m=CURVE_RANGE_M)
            value, sigma, s_px, s_cal, rng, gap = measure(rig, left, right, m.kind, sigmas)
        except MeasurementError as e:
            raise MeasurementError(f"{m.name} ({m.set}/{m.pair}): {e}") from None
        r = Result(m, left, right, value, sigma, s_px, s_cal, rng, gap, warnings)
        if truth and m.name in truth:
            r.true_mm = float(truth[m.name]["value_mm"])
        if pinhole_rig is not None:
            try:
                r.pinhole_mm = measure(pinhole_rig, left, right, m.kind, sigmas)[0]
            except MeasurementError:  # the baseline cannot triangulate it: no comparison for this one
                r.warnings.append("baseline (a) cannot measure it")
        results.append(r)
    return results


def _fmt(v, spec=".2f", none="-"):
    return none if v is None else format(v, spec)


def results_table(results: list[Result]) -> str:
    """The measurements as a Markdown table, then summary lines per kind (where truth is known)."""
    lines = ["| measurement | range (m) | measured (mm) | sigma (mm) | true (mm) | error (mm) | error / sigma "
             "| pinhole (a) error (mm) |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        e = r.error_mm
        pin = None if r.pinhole_mm is None or r.true_mm is None else r.pinhole_mm - r.true_mm
        lines.append(f"| {r.clicked.name} | {r.range_m:.2f} | {r.value_mm:.2f} | {r.sigma_mm:.2f} | {_fmt(r.true_mm)} "
                     f"| {_fmt(e, '+.2f')} | {_fmt(None if e is None else e / r.sigma_mm, '+.2f')} | {_fmt(pin, '+.2f')} |")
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


def results_columns(results: list[Result]) -> dict:
    """The CSV columns of measurements.csv."""
    def col(f):
        return [f(r) for r in results]
    nan = float("nan")
    return {"set": col(lambda r: r.clicked.set), "pair": col(lambda r: r.clicked.pair),
            "measurement": col(lambda r: r.clicked.name), "kind": col(lambda r: r.clicked.kind),
            "value_mm": col(lambda r: r.value_mm), "sigma_mm": col(lambda r: r.sigma_mm),
            "sigma_pixels_mm": col(lambda r: r.sigma_pixels_mm),
            "sigma_calibration_mm": col(lambda r: nan if r.sigma_calibration_mm is None else r.sigma_calibration_mm),
            "range_m": col(lambda r: r.range_m), "gap_mm": col(lambda r: r.gap_mm),
            "true_mm": col(lambda r: nan if r.true_mm is None else r.true_mm),
            "error_mm": col(lambda r: nan if r.true_mm is None else r.error_mm),
            "pinhole_a_mm": col(lambda r: nan if r.pinhole_mm is None else r.pinhole_mm),
            "pixels": col(lambda r: json.dumps(np.column_stack([r.left, r.right]).round(3).tolist())),
            "warnings": col(lambda r: "; ".join(r.warnings))}


def _calibration_lines(outcome, truth_rig: StereoRig | None) -> list[str]:
    r, a = outcome.refractive, outcome.air
    lines = [f"calibration: in air RMS {a.rms_stereo_px:.3f} px ({len(outcome.air_detections.stereo_views)} pairs), "
             f"underwater RMS {r.rms_px:.3f} px ({len(outcome.water_detections.stereo_views)} pairs)"]
    for side in ("left", "right"):
        d, sd = r.parameters[f"{side}.interface_distance_m"]
        tilt, st = r.parameters[f"{side}.tilt_deg"]
        true = ""
        if truth_rig is not None:
            port = getattr(truth_rig, side).port
            true = f" (true {port.interface_distance_m * 1e3:.2f} mm, {port.tilt_deg:.2f} deg)"
        lines.append(f"  {side} port: d = {d * 1e3:.2f} +- {sd * 1e3:.2f} mm, tilt = {tilt:.2f} +- {st:.2f} deg{true}")
    return lines + [f"  warning: {w}" for w in r.warnings]


def read_truth(path: Path | None) -> dict | None:
    """truth.json ({"measurements": {name: {"kind", "value_mm"}}, "rig": ...}), or None without one."""
    if path is None or not path.is_file():
        return None
    try:
        truth = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(truth, dict) or not all(isinstance(v, dict) and "value_mm" in v
                                                  for v in truth.get("measurements", {}).values()):
            raise ValueError("expected {\"measurements\": {name: {\"value_mm\": ...}}}")
    except (OSError, UnicodeDecodeError, ValueError, AttributeError) as e:
        raise ProjectError(f"{path}: cannot read it ({e})") from None
    truth.setdefault("measurements", {})
    return truth


def check_output(out: Path, overwrite: bool) -> None:
    """The output folder may exist only empty, unless overwriting was asked for."""
    if out.exists() and not out.is_dir():
        raise ProjectError(f"{out}: is a file, not an output folder")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ProjectError(f"{out}: exists and is not empty; choose another output folder or allow overwriting")


def run_project(project: Project, out, *, overwrite: bool = False, processes: int = 2, progress=print) -> dict:
    """The main job: writes ``out``/calibration/ (rig.json, report), ``out``/rectified/<set>/,
    ``out``/measurements.csv, ``out``/surfaces/<set>/<pair>.ply and ``out``/summary.md; returns
    {"outcome", "results", "table", "correction", "surfaces"}. ``progress(str)`` hears each step."""
    from .calibration.pipeline import calibrate_sets, write_outcome
    from .rectified_images import correct_set
    from .targets import parse_target

    out = Path(out)
    check_output(out, overwrite)
    clicked = read_clicks(project.clicks, project.scenes) if project.clicks else []
    check_clicked(clicked, project.scenes)  # before the minutes of calibration
    truth = read_truth(project.truth)
    truth_rig = StereoRig.from_dict(truth["rig"]) if truth and "rig" in truth else None
    air_set, water_set = read_stereo_set(project.air), read_stereo_set(project.water)
    progress(f"calibrating: {len(air_set)} pairs in air, {len(water_set)} underwater, target {project.target}")
    outcome = calibrate_sets(air_set, water_set, parse_target(project.target), project.facts, processes=processes)
    out.mkdir(parents=True, exist_ok=True)
    write_outcome(outcome, out / "calibration", project.facts, overwrite=overwrite)
    rig = outcome.refractive.rig
    lines = _calibration_lines(outcome, truth_rig)
    correction = {}
    for name, folder in project.scenes.items():
        progress(f"correcting {name}: rectified images for {project.range_m[0]:g}-{project.range_m[1]:g} m")
        correction[name] = correct_set(rig, read_stereo_set(folder), out / "rectified" / name,
                                       depth_range_m=project.range_m, overwrite=overwrite)
        res = correction[name]["residual_px"]
        lines.append(f"correction {name}: {len(correction[name]['pairs_written'])} pairs rectified, residual max "
                     f"{res['left']['max_px']:.2f} / {res['right']['max_px']:.2f} px (left / right)")
    progress(f"measuring: {len(clicked)} clicked measurements")
    results = measure_clicks(rig, clicked, project.scenes, pixel_sigma=project.pixel_sigma_px,
                             truth=truth["measurements"] if truth else None,
                             pinhole_rig=outcome.baseline.rig if outcome.baseline else None)
    write_table(out / "measurements.csv", results_columns(results), overwrite=overwrite)  # (header only: none)
    surfaces = []
    for name, depth_range in project.surfaces.items():
        progress(f"reconstructing {name}: dense surfaces at {depth_range[0]:g}-{depth_range[1]:g} m")
        surfaces += reconstruct_set(rig, name, read_stereo_set(project.scenes[name]), out / "surfaces" / name,
                                    depth_range, overwrite=overwrite)
    lines += [f"surface {s['set']}/{s['pair']}: {s['points']} points, {s['triangles']} triangles at "
              f"{s['near_m']:.2f}-{s['far_m']:.2f} m, ray gap median {s['gap_median_mm']:.2f} mm" for s in surfaces]
    table = "\n".join(lines) + "\n\n" + results_table(results)
    atomic_write_text(out / "summary.md", f"# {project.name}\n\n{table}\n", overwrite=overwrite)
    return {"outcome": outcome, "results": results, "table": table, "correction": correction, "surfaces": surfaces}


def reconstruct_set(rig: StereoRig, set_name: str, stereo_set, out: Path, depth_range, *,
                    overwrite: bool = False) -> list[dict]:
    """The dense surface of every pair of ``stereo_set`` as ``out``/<pair>.ply; one summary per pair."""
    from .correction import rectify
    from .reconstruction import reconstruct_pair, write_ply
    from .rectified_images import StereoMaps

    rectification = rectify(rig, depth_range)
    maps = StereoMaps(rectification)
    out.mkdir(parents=True, exist_ok=True)
    summaries = []
    for name, left, right in zip(stereo_set.names, stereo_set.left_paths, stereo_set.right_paths):
        try:
            s = reconstruct_pair(rectification, maps, load_grey(left), load_grey(right))
        except UWStereoError as e:
            raise ProjectError(f"surface {set_name}/{name}: {e}") from None
        path = write_ply(out / (Path(name).stem + ".ply"), s.points, s.grey, s.faces, overwrite=overwrite)
        summaries.append({"set": set_name, "pair": name, "path": str(path), "points": len(s.points),
                          "triangles": len(s.faces), "near_m": float(s.points[:, 2].min()),
                          "far_m": float(s.points[:, 2].max()), "gap_median_mm": float(np.median(s.gap_m) * 1e3)})
    return summaries
