"""A survey folder: ``survey.json`` (docs/surveys.md) naming one calibration, the stereo sets (one
per deployment, transect or video's frame pairs: folders with left/ and right/), the distance range,
the dense-surface settings, optionally a detector's detections and the quality rules; read and
checked before any work. Every pair becomes a :class:`PairTask`, a plain value a worker process
can run without the folder.

Units: metres and pixels; the file's ``*_mm`` and ``*_px`` fields say theirs.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, fields
from pathlib import Path

from ..errors import UWStereoError
from ..geometry.rig import StereoRig
from ..imaging.imagesets import output_stems, read_stereo_set
from ..io.arrays import finite_number
from ..io.jsonfile import read_json
from ..measurement.dataset import QualityRules

SURVEY_FILE = "survey.json"
SURVEY_KIND, SURVEY_SCHEMA = "uw_stereo.survey", 1


class SurveyError(UWStereoError, ValueError):
    """A survey folder, or its survey.json, that cannot be used as it is."""


#: the name (and model/ folder) of the one model of all sets (survey.json "model": "joined"); no set may be named so
JOINED = "all_sets"


@dataclass(frozen=True)
class PairTask:
    """One pair's work: its images, where its outputs go (``out``/pairs/<set>/<stem>.*), the rig (as
    its JSON text, so the task travels to any worker) and the settings."""

    set: str
    pair: str
    stem: str
    left: str
    right: str
    rig_json: str
    range_m: tuple
    step_px: int
    left_detections: tuple = ()  # the pair's detections in its left image (measurement.detections.Detection)
    right_detections: tuple = ()  # and in its right image (project.seeds.locate told them apart)
    refine: str = "match"
    detector_sigma_px: float = 1.0
    refine_surface: bool = False


@dataclass(frozen=True)
class VideoSource:
    """A pair of videos of the survey, turned into a stereo set (``out``/frames/<name>) before the
    pairs: every ``step``-th frame, synchronised by a frame ``offset``, a ``flash`` or the ``audio``
    (the two WAV tracks, or the videos' own sound: imaging.audio.sound_sync)."""

    name: str
    left: Path
    right: Path
    step: int = 25
    offset: int = 0
    flash: bool = False
    audio: tuple | None = None  # (left WAV or None, right WAV or None): the sound decides the pairing
    max_pairs: int | None = None


@dataclass(frozen=True)
class Survey:
    """What survey.json says, paths resolved against the survey folder."""

    folder: Path
    name: str
    rig: StereoRig
    sets: dict  # name -> folder
    range_m: tuple
    step_px: int = 4
    detections: Path | None = None
    refine: str = "match"
    detector_sigma_px: float = 1.0
    quality: QualityRules = field(default_factory=QualityRules)
    videos: tuple = ()  # VideoSource values
    refine_surfaces: bool = False  # refine every dense point photometrically (several times the pair's time)
    model: bool | str = False  # one model of each set once its pairs are done, or "joined": one of all the sets
    # (survey.model); not in the fingerprint: the pairs do not depend on it, and a model is made from them alone

    def tasks(self, frames: dict | None = None) -> list[PairTask]:
        """Every pair of every set, then of every video's frames (``frames`` {video name: its
        stereo-set folder}), in that order (the order of the outputs' tables)."""
        from ..measurement.detections import read_detections
        from ..project.seeds import locate

        sets = dict(self.sets, **(frames or {}))
        by_pair = {}
        if self.detections is not None:
            located = locate(read_detections(self.detections), sets)
            by_pair = {key: (tuple(sides["left"]), tuple(sides["right"])) for key, sides in located.items()}
        rig_json = json.dumps(self.rig.to_dict(), sort_keys=True)
        out = []
        for name, folder in sets.items():
            s = read_stereo_set(folder)
            if tuple(s.image_size) != tuple(self.rig.left.image_size):
                raise SurveyError(f"set {name}: the images are {s.image_size[0]}x{s.image_size[1]} px, the "
                                  f"calibration is for {self.rig.left.image_size[0]}x{self.rig.left.image_size[1]} px")
            for pair, stem, left, right in zip(s.names, output_stems(s), s.left_paths, s.right_paths):
                out.append(PairTask(name, pair, stem, str(left), str(right), rig_json, self.range_m, self.step_px,
                                    *by_pair.get((name, pair), ((), ())), self.refine, self.detector_sigma_px,
                                    self.refine_surfaces))
        return out

    def fingerprint(self) -> str:
        """A digest of everything the outputs depend on (a rerun continues only the same survey)."""
        settings = {"rig": self.rig.to_dict(), "sets": {k: str(v.resolve()) for k, v in self.sets.items()},
                    "range_m": list(self.range_m), "step_px": self.step_px, "refine": self.refine,
                    "detector_sigma_px": self.detector_sigma_px,
                    "detections": hashlib.sha1(self.detections.read_bytes()).hexdigest() if self.detections else None,
                    "videos": [[v.name, str(v.left.resolve()), v.left.stat().st_size, str(v.right.resolve()),
                                v.right.stat().st_size, v.step, v.offset, v.flash, v.audio and [str(a) for a in v.audio],
                                v.max_pairs] for v in self.videos]}
        if self.refine_surfaces:  # only then: a survey begun before the option resumes as it was
            settings["refine_surfaces"] = True
        return hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()


def load_survey(folder) -> Survey:
    """Read and check ``folder``/survey.json; a SurveyError says what is missing or wrong."""
    folder = Path(folder)
    path = folder / SURVEY_FILE
    if not path.is_file():
        raise SurveyError(f"{folder}: not a uw-stereo survey (no {SURVEY_FILE} in it)")
    d = read_json(path, SurveyError, what="survey file")
    if not isinstance(d, dict):
        raise SurveyError(f"{path}: expected an object with the survey's settings")
    if d.get("kind", SURVEY_KIND) != SURVEY_KIND or d.get("schema_version", SURVEY_SCHEMA) != SURVEY_SCHEMA:
        raise SurveyError(f"{path}: a {d.get('kind')!r} file of schema {d.get('schema_version')!r}, not a uw-stereo "
                          f"survey ({SURVEY_KIND!r}, schema {SURVEY_SCHEMA})")
    known = {"kind", "schema_version", "name", "rig", "sets", "videos", "range_m", "step_px", "refine_surfaces",
             "model", "detections", "quality"}
    unknown = sorted(set(d) - known)
    if unknown:
        raise SurveyError(f"{path}: unknown setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    rig_name, sets = d.get("rig"), d.get("sets")
    if not isinstance(rig_name, str) or not rig_name:
        raise SurveyError(f"{path}: 'rig' must name the calibration's rig JSON file, got {rig_name!r}")
    videos = _videos(d.get("videos", []), folder, path)
    sets = [] if sets is None and videos else sets
    if not isinstance(sets, list) or not all(isinstance(s, str) and s for s in sets) or not (sets or videos):
        raise SurveyError(f"{path}: 'sets' must be a list of stereo-set folder names (or 'videos' given), got {sets!r}")
    if len(set(sets) | {v.name for v in videos}) != len(sets) + len(videos):
        raise SurveyError(f"{path}: 'sets' and 'videos' name a set twice")
    rig = StereoRig.load_json(folder / rig_name)
    where = f"{path}: range_m"
    rng = d.get("range_m")
    if not isinstance(rng, list) or len(rng) != 2:
        raise SurveyError(f"{where}: expected [near, far] in metres, got {rng!r}")
    near, far = (finite_number(v, where, SurveyError) for v in rng)
    if not 0 < near < far:
        raise SurveyError(f"{where}: expected 0 < near < far (m), got {near:g}, {far:g}")
    step = d.get("step_px", 4)
    if isinstance(step, bool) or not isinstance(step, int) or not 1 <= step <= 64:
        raise SurveyError(f"{path}: step_px must be a whole number of pixels from 1 to 64, got {step!r}")
    refine_surfaces, model = d.get("refine_surfaces", False), d.get("model", False)
    if not isinstance(refine_surfaces, bool):
        raise SurveyError(f"{path}: refine_surfaces must be true or false, got {refine_surfaces!r}")
    if not isinstance(model, bool) and model != "joined":
        raise SurveyError(f"{path}: model must be true (one model of each set), \"joined\" (one of all the sets "
                          f"together) or false, got {model!r}")
    if model == "joined" and JOINED in sets + [v.name for v in videos]:
        raise SurveyError(f"{path}: a set is named {JOINED}, the name of the joined model: rename it")
    det = d.get("detections")
    det_file, refine, sigma = None, "match", 1.0
    if det is not None:
        if not isinstance(det, dict) or not isinstance(det.get("file"), str):
            raise SurveyError(f"{path}: detections must be {{\"file\": ..., \"refine\": match|corner|none, "
                              f"\"detector_sigma_px\": ...}}, got {det!r}")
        det_file, refine = folder / det["file"], det.get("refine", "match")
        sigma = finite_number(det.get("detector_sigma_px", 1.0), f"{path}: detections: detector_sigma_px", SurveyError)
        if refine not in ("match", "corner", "none") or not sigma > 0:
            raise SurveyError(f"{path}: detections: refine must be match, corner or none and detector_sigma_px > 0, "
                              f"got {refine!r}, {sigma!r}")
        if not det_file.is_file():
            raise SurveyError(f"{path}: detections: {det_file} does not exist")
    quality = d.get("quality", {})
    names = [f.name for f in fields(QualityRules)]
    if not isinstance(quality, dict) or any(k not in names for k in quality):
        raise SurveyError(f"{path}: quality must be {{rule: threshold}} with rules from {', '.join(names)}")
    try:
        rules = QualityRules(**quality)
    except UWStereoError as e:
        raise SurveyError(f"{path}: {e}") from None
    survey = Survey(folder=folder, name=str(d.get("name") or folder.name), rig=rig,
                    sets={name: folder / name for name in sets}, range_m=(near, far), step_px=step,
                    detections=det_file, refine=refine, detector_sigma_px=sigma, quality=rules, videos=videos,
                    refine_surfaces=refine_surfaces, model=model)
    return survey


def _videos(given, folder: Path, path: Path) -> tuple:
    """The VideoSource of each entry of survey.json's 'videos', checked (files, numbers, one way to sync)."""
    from ..imaging.video import frame_count

    if not isinstance(given, list):
        raise SurveyError(f"{path}: 'videos' must be a list of {{name, left, right, step, offset | flash | audio}}")
    out = []
    for k, v in enumerate(given, start=1):
        where = f"{path}: videos: entry {k}"
        if not isinstance(v, dict) or not all(isinstance(v.get(f), str) and v.get(f) for f in ("name", "left", "right")):
            raise SurveyError(f"{where}: expected an object with name, left and right (video files), got {v!r}")
        unknown = sorted(set(v) - {"name", "left", "right", "step", "offset", "flash", "audio", "max_pairs"})
        if unknown:
            raise SurveyError(f"{where}: unknown setting(s) {', '.join(unknown)}")
        step, offset, pairs = v.get("step", 25), v.get("offset", 0), v.get("max_pairs")
        for name, value, low in (("step", step, 1), ("offset", offset, None), ("max_pairs", pairs, 1)):
            if value is None and name == "max_pairs":
                continue
            if isinstance(value, bool) or not isinstance(value, int) or (low is not None and value < low):
                raise SurveyError(f"{where}: {name} must be a whole number{f' >= {low}' if low else ''}, got {value!r}")
        audio = v.get("audio")
        if audio is not None and audio is not True and not (isinstance(audio, list) and len(audio) == 2
                                                            and all(isinstance(a, str) for a in audio)):
            raise SurveyError(f"{where}: audio must be true (the videos' own sound) or [left WAV, right WAV]")
        if bool(v.get("flash")) + (audio is not None) + ("offset" in v) > 1:
            raise SurveyError(f"{where}: give one of offset, flash and audio (three ways to pair the frames)")
        left, right = folder / v["left"], folder / v["right"]
        frame_count(left), frame_count(right)  # both open, now
        wavs = None if audio is None else ((None, None) if audio is True else tuple(folder / a for a in audio))
        for wav in wavs or ():
            if wav is not None and not wav.is_file():
                raise SurveyError(f"{where}: audio: {wav} does not exist")
        out.append(VideoSource(v["name"], left, right, step, offset, bool(v.get("flash")), wavs, pairs))
    return tuple(out)
