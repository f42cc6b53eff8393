"""The whole calibration from two stereo image sets: detect the target in air and underwater,
calibrate in air, calibrate the housings underwater, fit baselines (a) and, given a scene set and the
measured baseline, (c), and write the rig and the report. The CLI (``python -m uw_stereo_addon calibrate``) and the Blender operator call this.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import CalibrationError
from ..geometry.refractive import paraxial_magnification
from ..imaging.imagesets import StereoSet, load_grey
from ..io.files import prepare_output_folder
from .air import AirCalibration, calibrate_air
from .baselines import PinholeBaseline, pinhole_underwater
from .observations import DetectionResult, detect_image, detect_set
from .refractive import HousingFacts, RefractiveCalibration, calibrate_refractive
from .report import write_report
from .selfcal import SelfCalibration, self_calibrate


@dataclass(frozen=True)
class CalibrationOutcome:
    air_detections: DetectionResult
    water_detections: DetectionResult
    air: AirCalibration
    refractive: RefractiveCalibration
    baseline: PinholeBaseline | None
    selfcal: SelfCalibration | None = None


def calibrate_sets(air_set: StereoSet, water_set: StereoSet, target, facts: tuple[HousingFacts, HousingFacts], *,
                   air_target=None, estimate_water: bool = False, free_extrinsics: bool = False, joint: bool = True,
                   processes: int = 2, dist_coeffs: int = 5, scene_set: StereoSet | None = None,
                   baseline_m: float | None = None, air_housings: bool = False,
                   shared_interface: bool = False) -> CalibrationOutcome:
    """Run every step; raises CalibrationError (or ImageSetError) with what to do when a step cannot.

    ``joint``: adjust the intrinsics and extrinsics with the housings, from the in-air and the
    underwater views together (honest sigmas, better port distances); False: the two-step
    method of [1] (in-air calibration kept fixed; docs/references.md). ``scene_set`` and ``baseline_m`` (both or neither): a
    stereo set of a textured scene and the measured baseline for baseline (c), self-calibration.
    ``air_housings``: the in-air images were taken with the housings on (modelled so in the joint
    adjustment); ``shared_interface``: both cameras look through one flat interface (a tank wall),
    described by the left housing's facts (see :func:`~.refractive.calibrate_refractive`)."""
    if (scene_set is None) != (baseline_m is None):
        raise CalibrationError("self-calibration (baseline (c)) needs both a scene set and the measured baseline")
    if tuple(air_set.image_size) != tuple(water_set.image_size):
        raise CalibrationError(f"the in-air images are {air_set.image_size[0]}x{air_set.image_size[1]} px and the "
                               f"underwater ones {water_set.image_size[0]}x{water_set.image_size[1]} px: the same "
                               f"cameras at the same settings are needed for both")
    air_det = detect_set(air_set, air_target or target, processes=processes)
    water_det = detect_set(water_set, target, processes=processes)
    for label, det, images in (("in-air", air_det, air_set), ("underwater", water_det, water_set)):
        if all(s.status == "not found" for s in det.statuses):
            swapped = _swapped_spec_found(det.target, images)
            hint = (f"it IS found as {swapped}: the spec has columns and rows swapped" if swapped else
                    "check the spec (chessboards count INNER corners: a board of 10 x 7 squares is "
                    "chessboard:9x6:<square mm>) and that the images show the board whole")
            raise CalibrationError(f"the target {det.target.spec} was found in none of the {len(det.statuses)} {label} "
                                   f"images: {hint}")
    air = calibrate_air(air_det, dist_coeffs=dist_coeffs)
    views = list(water_det.stereo_views)
    refractive = calibrate_refractive(air.left, air.right, air.R, air.T, views, facts,
                                      estimate_water=estimate_water, free_extrinsics=free_extrinsics,
                                      air_views=list(air_det.stereo_views) if joint else (),
                                      air_housings=air_housings, shared_interface=shared_interface)
    # the pinhole starts from the in-air focal lengths times the housing's magnification (~n_water for a
    # flat port, ~1 for a dome)
    magnification = paraxial_magnification(refractive.rig.left.port)
    baseline = (pinhole_underwater(views, water_det.image_size, air.left, air.right, n_water=magnification)
                if len(views) >= 3 else None)  # a single-image calibration has no baseline (a)
    selfcal = self_calibrate(scene_set, baseline_m) if scene_set is not None else None
    return CalibrationOutcome(air_det, water_det, air, refractive, baseline, selfcal)


def _swapped_spec_found(target, stereo_set: StereoSet, tries: int = 3) -> str | None:
    """The spec with columns and rows swapped if that target is found in one of the first left
    images (the commonest spec mistake), else None."""
    if not (hasattr(target, "cols") and hasattr(target, "rows")) or target.cols == target.rows:
        return None
    swapped = dataclasses.replace(target, cols=target.rows, rows=target.cols)
    for path in stereo_set.left_paths[:tries]:
        if detect_image(load_grey(path), swapped).found:
            return swapped.spec
    return None


def write_outcome(outcome: CalibrationOutcome, out_dir, facts, *, overwrite: bool = False) -> dict:
    """rig.json (the refractive rig), rig_opencv.yaml, rig_pinhole_underwater.json (a),
    rig_selfcal.json (c) and the report."""
    out = prepare_output_folder(out_dir)
    rig = outcome.refractive.rig
    rig.save_json(out / "rig.json", overwrite=overwrite)
    rig.export_opencv_yaml(out / "rig_opencv.yaml", overwrite=overwrite)
    if outcome.baseline is not None:
        outcome.baseline.rig.save_json(out / "rig_pinhole_underwater.json", overwrite=overwrite)
    if outcome.selfcal is not None:
        outcome.selfcal.rig.save_json(out / "rig_selfcal.json", overwrite=overwrite)
    statuses = {"in_air": outcome.air_detections.statuses, "underwater": outcome.water_detections.statuses}
    return write_report(out, refractive=outcome.refractive, air=outcome.air, baseline=outcome.baseline,
                        views=list(outcome.water_detections.stereo_views),
                        image_size=outcome.water_detections.image_size, facts=facts, statuses=statuses,
                        selfcal=outcome.selfcal, overwrite=overwrite)
