"""uw-stereo core: refractive underwater stereo photogrammetry, as plain Python + numpy.

``import uw_stereo_addon as uws`` gives what a user script needs (docs/api.md shows a whole job):

- models: :class:`PinholeCamera`, :class:`FlatPort`, :class:`DomePort`, :class:`FlatInterface` (a
  wall shared by both cameras), :class:`RefractiveCamera`, :class:`StereoRig`
  (``StereoRig.load_json`` / ``save_json``), :func:`water_index`, :func:`normal_from_tilt`;
- images: :func:`read_stereo_set`, :func:`pair_by_pattern`, :func:`load_grey`, :func:`parse_target`;
- calibration: :func:`calibrate_sets` (in air, Zhang 2000; underwater, bundle adjustment of the exact
  refractive projection; the baselines), :func:`write_outcome`, :class:`HousingFacts`; one camera at
  a time: :func:`calibrate_single`, :func:`detect_views`, :func:`held_out_rms`;
- correction: :func:`rectify`, :class:`StereoMaps`, :func:`correct_set` (virtual pinhole, rectified images);
- 3-D: :func:`triangulate` (exact, through the ports), :func:`reconstruct_pair` (dense surface),
  :func:`write_ply` / :func:`read_ply`;
- measurement: :func:`measure_polyline`, :func:`measure_height`, :func:`fit_plane`; the field
  dataset (:class:`Record`, :class:`QualityRules`, :func:`write_dataset` / :func:`read_dataset`,
  :func:`write_fish_table`) and a detector's seeds (:func:`read_detections`,
  :func:`clicked_from_detections`);
- planning: :class:`RigDesign` (a planned rig), :class:`Grid`, :func:`predict_volume` (precision over
  the working volume), :func:`length_sigma`, :func:`pinhole_absorbed_rig`, :func:`write_prediction`;
- projects: :func:`load_project`, :func:`read_clicks`, :func:`refine_clicks`, :func:`run_project`;
- surveys: :func:`load_survey`, :func:`run_survey` (every pair on a Dask cluster, resumable);
- every error class, all derived from :class:`UWStereoError`.

Units and frames (docs/conventions.md): metres and radians in the whole core API (millimetres and
degrees only where a name says so, e.g. ``value_mm``, ``tilt_deg``), OpenCV camera frames (x right,
y down, z forward), OpenCV pixels ((0, 0) is the centre of the top-left pixel), the left camera frame
is the rig frame and X_right = R @ X_left + T.

The package never imports bpy, mathutils, gpu or bmesh (tests/core/test_no_bpy.py); its folders are
layers, each importing only lower ones (tests/core/test_layers.py, docs/architecture.md).
"""

import sys as _sys

if _sys.argv[:1] == ["-m"]:  # `python -m uw_stereo_addon` is starting (cli/signals.py)
    from .cli.signals import quiet_start

    quiet_start()

from .calibration.pipeline import CalibrationOutcome, calibrate_sets, write_outcome
from .calibration.refractive import HousingFacts
from .calibration.single import calibrate_single, detect_views, held_out_rms
from .errors import (CalibrationError, CameraModelError, HousingGeometryError, RigFileError, ShapeError,
                     UWStereoError, ValueRangeError)
from .geometry.camera import PinholeCamera
from .geometry.dome import DomePort
from .geometry.interface import FlatInterface
from .geometry.ports import FlatPort, normal_from_tilt, water_index
from .geometry.refractive import Projection, Rays, RefractiveCamera, refract
from .geometry.rig import StereoRig
from .imaging.imagesets import ImageSetError, StereoSet, load_grey, pair_by_pattern, read_stereo_set
from .imaging.targets import TargetSpecError, parse_target
from .imaging.video import VideoError
from .io.files import OutputExistsError, OutputFolderError
from .io.ply import PlyError, read_ply, write_ply
from .io.tables import TableError
from .measurement.dataset import DatasetError, QualityRules, Record, read_dataset, write_dataset, write_fish_table
from .measurement.detections import DetectionError, read_detections
from .measurement.measures import MeasurementError, fit_plane, measure_height, measure_polyline
from .planning.design import DesignError, RigDesign
from .planning.pinhole import pinhole_absorbed_rig
from .planning.precision import Grid, length_sigma, predict_volume
from .planning.report import write_prediction
from .project.clicks import read_clicks, refine_clicks
from .project.config import ProjectError, load_project
from .project.job import run_project
from .project.seeds import clicked_from_detections
from .survey.folder import SurveyError, load_survey
from .survey.job import run_survey
from .reconstruction.dense import ReconstructionError, reconstruct_pair
from .reconstruction.sfm import SfmError
from .reconstruction.triangulation import triangulate
from .rectification.correction import CorrectionError, rectify
from .rectification.images import StereoMaps, correct_set

__all__ = [
    # models
    "DomePort", "FlatInterface", "FlatPort", "PinholeCamera", "Projection", "Rays", "RefractiveCamera", "StereoRig",
    "normal_from_tilt",
    "refract", "water_index",
    # images
    "StereoSet", "load_grey", "pair_by_pattern", "parse_target", "read_stereo_set",
    # calibration, correction, 3-D, measurement, projects
    "CalibrationOutcome", "HousingFacts", "calibrate_sets", "write_outcome", "calibrate_single", "detect_views",
    "held_out_rms",
    "StereoMaps", "correct_set", "rectify",
    "read_ply", "reconstruct_pair", "triangulate", "write_ply",
    "fit_plane", "measure_height", "measure_polyline",
    "QualityRules", "Record", "read_dataset", "write_dataset", "write_fish_table", "read_detections",
    "clicked_from_detections",
    "load_project", "read_clicks", "refine_clicks", "run_project",
    "load_survey", "run_survey",
    # planning
    "Grid", "RigDesign", "length_sigma", "pinhole_absorbed_rig", "predict_volume", "write_prediction",
    # errors
    "CalibrationError", "CameraModelError", "CorrectionError", "DatasetError", "DesignError", "DetectionError",
    "HousingGeometryError", "ImageSetError",
    "MeasurementError", "OutputExistsError", "OutputFolderError", "PlyError", "ProjectError", "ReconstructionError",
    "RigFileError", "SfmError", "ShapeError", "SurveyError", "TableError", "TargetSpecError", "UWStereoError", "ValueRangeError",
    "VideoError",
]
