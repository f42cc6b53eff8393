"""Baseline (c): self-calibration of a pinhole stereo rig from scene features and a known baseline
(O'Byrne et al. 2016's alternative when no board was imaged).

Structure from motion (pycolmap, SIFT, exhaustive matching, incremental mapping) on all the images
of a stereo set, one camera per folder: per camera a SIMPLE_RADIAL pinhole (one focal length, one
radial coefficient, refraction absorbed as in baseline (a); the principal point stays at the image
centre, O'Byrne et al. 2016), every image's pose, the scene points. The stereo pose R, T is the median over the
pairs of the right camera's pose relative to the left one; the reconstruction's scale comes from
the measured baseline (the only metric input): |T| = ``baseline_m``. The scene must not move between
a pair's two images (synchronised shots) and needs texture; several pairs from different places
(or of a scene that was moved, as in the renders) give the structure that fixes the focal lengths.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CalibrationError
from ..geometry.camera import PinholeCamera
from ..geometry.poses import nearest_rotation
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig
from ..imaging.imagesets import StereoSet

MIN_PAIRS = 2


@dataclass(frozen=True)
class SelfCalibration:
    """The rig (no housings), the reprojection RMS of the reconstruction (px), the pairs whose two
    images were both registered, the number of scene points, and per camera (value) f, k1."""

    rig: StereoRig
    rms_px: float
    pairs_used: int
    points: int
    parameters: dict


def self_calibrate(stereo_set: StereoSet, baseline_m: float, *, work_dir=None) -> SelfCalibration:
    """Baseline (c) for the images of ``stereo_set`` and the measured distance between the
    cameras' centres ``baseline_m`` (m). ``work_dir``: where pycolmap's database and images go
    (default: a temporary folder, removed afterwards)."""
    import pycolmap

    if not (np.isfinite(baseline_m) and baseline_m > 0):
        raise CalibrationError(f"self-calibration needs the measured baseline (> 0 m), got {baseline_m}")
    if len(stereo_set) < MIN_PAIRS:
        raise CalibrationError(f"self-calibration: {len(stereo_set)} pair(s), at least {MIN_PAIRS} are needed "
                               f"(better 6+, from different places)")
    tmp = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="uw_selfcal_"))
    try:
        images = tmp / "images"
        for side, paths in (("left", stereo_set.left_paths), ("right", stereo_set.right_paths)):
            (images / side).mkdir(parents=True, exist_ok=True)
            for name, path in zip(stereo_set.names, paths):
                shutil.copyfile(path, images / side / (Path(name).stem + Path(path).suffix))
        database = tmp / "database.db"
        w, h = stereo_set.image_size
        reader = pycolmap.ImageReaderOptions(camera_model="SIMPLE_RADIAL",
                                             camera_params=f"{1.2 * max(w, h)},{w / 2},{h / 2},0")
        pycolmap.extract_features(database, images, camera_mode=pycolmap.CameraMode.PER_FOLDER,
                                  reader_options=reader, device=pycolmap.Device.cpu)
        pycolmap.match_exhaustive(database, device=pycolmap.Device.cpu)
        options = pycolmap.IncrementalPipelineOptions(ba_refine_principal_point=False, multiple_models=False,
                                                      num_threads=2, random_seed=0)
        (tmp / "sparse").mkdir(exist_ok=True)
        models = pycolmap.incremental_mapping(database, images, tmp / "sparse", options=options)
        if not models:
            raise CalibrationError("self-calibration: no reconstruction from the features; the scene needs texture "
                                   "seen from several places")
        rec = max(models.values(), key=lambda r: r.num_reg_images())
        return _rig_from_reconstruction(rec, stereo_set, baseline_m)
    finally:
        if work_dir is None:
            shutil.rmtree(tmp, ignore_errors=True)


def _rig_from_reconstruction(rec, stereo_set: StereoSet, baseline_m: float) -> SelfCalibration:
    poses = {}
    for image in rec.images.values():
        if image.has_pose:
            pose = image.cam_from_world()
            poses[image.name] = (np.array(pose.rotation.matrix()), np.array(pose.translation), image.camera_id)
    rel_R, rel_t, cams = [], [], {}
    for name, lp in zip(stereo_set.names, stereo_set.left_paths):
        file = Path(name).stem + lp.suffix
        left, right = poses.get(f"left/{file}"), poses.get(f"right/{file}")
        if left is None or right is None:
            continue
        (Rl, tl, cl), (Rr, tr, cr) = left, right
        rel_R.append(Rr @ Rl.T)  # right_from_left
        rel_t.append(tr - Rr @ Rl.T @ tl)
        cams = {"left": cl, "right": cr}
    if len(rel_R) < MIN_PAIRS:
        raise CalibrationError(f"self-calibration: only {len(rel_R)} pair(s) had both images registered; at least "
                               f"{MIN_PAIRS} are needed (more texture, more overlap between the pairs)")
    R = nearest_rotation(np.median(np.array(rel_R), axis=0))
    t = np.median(np.array(rel_t), axis=0)
    T = t / np.linalg.norm(t) * baseline_m
    cameras, params = [], {}
    for side in ("left", "right"):
        cam = rec.cameras[cams[side]]
        f, cx, cy, k1 = (float(v) for v in cam.params)
        # pycolmap puts (0.5, 0.5) at the centre of the top-left pixel, OpenCV (0, 0)
        cameras.append(RefractiveCamera(pinhole=PinholeCamera(
            K=[[f, 0.0, cx - 0.5], [0.0, f, cy - 0.5], [0.0, 0.0, 1.0]], image_size=stereo_set.image_size,
            dist=(k1, 0.0, 0.0, 0.0, 0.0))))
        params[f"{side}.f"], params[f"{side}.k1"] = f, k1
    rig = StereoRig(left=cameras[0], right=cameras[1], R=R, T=T,
                    metadata={"calibration": "baseline (c): self-calibration (pycolmap) with a known baseline"})
    errors = [p.error for p in rec.points3D.values()]
    return SelfCalibration(rig=rig, rms_px=float(np.sqrt(np.mean(np.square(errors)))) if errors else float("nan"),
                           pairs_used=len(rel_R), points=len(errors), parameters=params)
