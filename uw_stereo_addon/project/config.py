"""A uw-stereo project folder's settings: ``project.json`` read and checked (docs/file-formats.md),
its truth file (synthetic projects) and the output folder rule.

Units: metres and pixels; the file's ``*_mm`` fields are converted here, at the edge.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path

from ..calibration.refractive import HousingFacts
from ..errors import UWStereoError
from ..geometry.ports import water_index
from ..io.arrays import finite_number
from ..io.jsonfile import read_json
from ..measurement.dataset import QualityRules

PROJECT_FILE = "project.json"
PROJECT_KIND, PROJECT_SCHEMA = "uw_stereo.project", 1  # project.json's "kind" and "schema_version", when given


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
    quality: QualityRules = field(default_factory=QualityRules)  # the rules each measurement is checked by
    air_housings: bool = False  # the in-air images were taken with the housings on
    shared_interface: bool = False  # both cameras look through one flat interface (the left facts)


def _get(d: dict, key: str, where: str, kind=None):
    """d[key], which must exist (and be of ``kind`` when given)."""
    if not isinstance(d, dict) or key not in d:
        raise ProjectError(f"{where}: no '{key}'")
    if kind is not None and not isinstance(d[key], kind):
        raise ProjectError(f"{where}: '{key}' must be {'an object' if kind is dict else 'a text' if kind is str else 'a list'}"
                           f", got {d[key]!r}")
    return d[key]


def _number(value, where: str) -> float:
    return finite_number(value, where, ProjectError, text=True)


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
    d = read_json(path, ProjectError, what="project file")
    where = str(path)
    if not isinstance(d, dict):
        raise ProjectError(f"{where}: expected an object with the project's settings")
    if d.get("kind", PROJECT_KIND) != PROJECT_KIND:
        raise ProjectError(f"{where}: a {d['kind']!r} file, not a uw-stereo project ({PROJECT_KIND!r})")
    if d.get("schema_version", PROJECT_SCHEMA) != PROJECT_SCHEMA:
        raise ProjectError(f"{where}: schema_version {d['schema_version']!r}; this uw-stereo reads version "
                           f"{PROJECT_SCHEMA} (a newer uw-stereo wrote it, or it is not a project file)")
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
        radius = h.get("dome_radius_mm")
        facts.append(HousingFacts(glass_thickness_m=_number(_get(h, "glass_thickness_mm", at),
                                                            f"{at}: glass_thickness_mm") * 1e-3,
                                  n_glass=_number(_get(h, "n_glass", at), f"{at}: n_glass"), n_water=n_water,
                                  initial_distance_m=_number(h.get("port_distance_guess_mm", 30.0),
                                                             f"{at}: port_distance_guess_mm") * 1e-3,
                                  dome_inner_radius_m=None if radius is None else
                                  _number(radius, f"{at}: dome_radius_mm") * 1e-3))
        try:
            facts[-1].start_port()
        except UWStereoError as e:
            raise ProjectError(f"{at}: {e}") from None
    flags = {}
    for key in ("air_housings", "shared_interface"):
        flags[key] = d.get(key, False)
        if not isinstance(flags[key], bool):
            raise ProjectError(f"{where}: '{key}' must be true or false, got {flags[key]!r}")
    if flags["shared_interface"] and any(f.dome_inner_radius_m is not None for f in facts):
        raise ProjectError(f"{where}: 'shared_interface' is a flat wall; the housings cannot also have a dome_radius_mm")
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
                   truth=folder / truth if truth else None, surfaces=_surfaces(d.get("surfaces", {}), scenes, where),
                   quality=_quality(d.get("quality", {}), where), **flags)


def _quality(given, where: str) -> QualityRules:
    """The project's quality rules: {rule: threshold} (measurement.dataset.QualityRules; the rest at
    their defaults)."""
    names = [f.name for f in fields(QualityRules)]
    if not isinstance(given, dict) or any(k not in names for k in given):
        raise ProjectError(f"{where}: quality must be {{rule: threshold}} with rules from {', '.join(names)}, got "
                           f"{given!r}")
    try:
        return QualityRules(**{k: _number(v, f"{where}: quality: {k}") for k, v in given.items()})
    except UWStereoError as e:
        raise ProjectError(f"{where}: {e}") from None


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
    except RecursionError:
        raise ProjectError(f"{path}: cannot read it (lists or objects nested too deeply)") from None
    truth.setdefault("measurements", {})
    for name, m in truth["measurements"].items():  # now, not when the results are tabulated after the work
        value = m["value_mm"]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProjectError(f"{path}: measurements: {name}: value_mm: expected a number (mm), got {value!r}")
        m["value_mm"] = _number(value, f"{path}: measurements: {name}: value_mm")
    return truth
