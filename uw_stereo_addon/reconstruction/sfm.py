"""Several pairs into one model: COLMAP (pycolmap) structure from motion on the RECTIFIED images
of a stereo set, with the calibrated rig as a known camera rig, then every scene point seen in both
images of a pair triangulated again exactly through the housings.

COLMAP assumes central cameras, so it gets the rectified virtual pinhole views (both with the same
intrinsics K, the right one shifted by the virtual baseline along x: a rig with a known relative
pose, so the model comes out in metres). COLMAP finds the poses of the pairs and the matches; the
3-D points are then recomputed from their ORIGINAL pixels (mapped back exactly) with the refractive
rays of the pair that sees them, and moved into the reference frame by that pair's pose.

Frames and units: metres, the LEFT camera frame of the first registered pair (the reference pair).
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..geometry.rig import StereoRig
from ..imaging.imagesets import StereoSet, load_grey, output_stems
from ..io.files import OutputExistsError, prepare_output_folder
from ..rectification.correction import rectify
from ..rectification.images import StereoMaps, write_image
from .triangulation import triangulate

MIN_PAIRS = 2
MAX_ERROR_PX = 2.0  # a model point is kept when every observation of it reprojects this close (exact model)
#: the adjustment on COLMAP's keypoints before their refinement on the images stops after this many steps:
#: it only has to bring each point within tracks.MAX_SHIFT_PX of its images (the adjustment after the
#: refinement runs to the end)
BEFORE_REFINEMENT_ITERATIONS = 8


class SfmError(UWStereoError, ValueError):
    """A set that does not give a multi-pair model (too few pairs, no overlap, no texture)."""


@dataclass(frozen=True)
class SfmModel:
    """``points`` (N, 3) m in the reference pair's left camera frame, ``grey`` (N,) uint8,
    ``left_from_reference`` {pair name: 4x4} for every registered pair (its left camera frame from
    the reference frame; the reference pair's is the identity), ``reference`` pair name,
    ``colmap_rms_px`` COLMAP's reprojection RMS in the rectified images, ``error_px`` (N,) each
    point's largest reprojection error in the ORIGINAL images through the exact housings, and
    ``adjusted_rms_px`` the exact adjustment's RMS (NaN without it), ``pose_sigma`` {pair: (6,)} the
    1-sigma of each pose from it (rotation rad, translation m; empty without it; on refined pixels
    widened by tracks.shared_pixel_factors)."""

    points: np.ndarray
    grey: np.ndarray
    left_from_reference: dict
    reference: str
    colmap_rms_px: float
    error_px: np.ndarray
    adjusted_rms_px: float = float("nan")
    pose_sigma: dict = field(default_factory=dict)


def _rig_config(rectification, pycolmap):
    """The rectified pair as a COLMAP rig: PINHOLE K (COLMAP's pixel centres at +0.5), the right
    sensor B to the right of the left one (rectified frames: X_right = X_left - (B, 0, 0))."""
    K = rectification.left.K
    w, h = rectification.left.image_size
    cam = pycolmap.Camera(model="PINHOLE", width=int(w), height=int(h),
                          params=[K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5])
    right_from_left = pycolmap.Rigid3d(pycolmap.Rotation3d(np.eye(3)),
                                       np.array([-rectification.baseline_m, 0.0, 0.0]))
    return pycolmap.RigConfig(cameras=[
        pycolmap.RigConfigCamera(ref_sensor=True, image_prefix="left/", camera=cam),
        pycolmap.RigConfigCamera(image_prefix="right/", camera=cam, cam_from_rig=right_from_left)]), cam


def reconstruct_set(rig: StereoRig, stereo_set: StereoSet, depth_range_m, *, work_dir=None,
                    progress=None, adjust_poses: bool = True, refine_pixels: bool = True,
                    sequential_overlap: int | None = None) -> SfmModel:
    """The multi-pair model of ``stereo_set`` (ORIGINAL images of the calibrated cameras) for scenes
    within ``depth_range_m`` (the rectification's range). ``work_dir``: where the rectified images
    and COLMAP's database go (default: a temporary folder, removed afterwards). ``adjust_poses``:
    refine COLMAP's poses and points exactly (the default; False: COLMAP's poses as they are);
    ``refine_pixels``: then move every observation onto its point's reference patch
    (tracks.refine_observations) and adjust again (the default; False: COLMAP's keypoints).
    ``sequential_overlap``: match each pair with that many pairs after it in the set's order only
    (a transect or a video, where only neighbours overlap; the time grows with the pairs, not their
    square), instead of every pair with every other."""
    import pycolmap

    if len(stereo_set) < MIN_PAIRS:
        raise SfmError(f"{len(stereo_set)} pair(s): a multi-pair model needs at least {MIN_PAIRS} overlapping pairs")
    if tuple(stereo_set.image_size) != tuple(rig.left.image_size):
        raise SfmError(f"the images are {stereo_set.image_size[0]}x{stereo_set.image_size[1]} px, the calibration is "
                       f"for {rig.left.image_size[0]}x{rig.left.image_size[1]} px")
    stems = output_stems(stereo_set)  # two pairs named alike would be one image to COLMAP
    rectification = rectify(rig, depth_range_m)
    maps = StereoMaps(rectification)
    tmp = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="uw_sfm_"))
    log_level, pycolmap.logging.minloglevel = pycolmap.logging.minloglevel, 1  # COLMAP's warnings and errors only
    try:
        images, rectified, originals = tmp / "images", {}, {}
        for k, stem in enumerate(stems):
            for side, path in (("left", stereo_set.left_paths[k]), ("right", stereo_set.right_paths[k])):
                originals[(side, stem)] = path
                grey = maps.remap(side, load_grey(path))
                rectified[(side, stem)] = grey
                (images / side).mkdir(parents=True, exist_ok=True)
                write_image(images / side / f"{stem}.png", grey, overwrite=True)
        if progress:
            progress(f"rectified {len(stereo_set)} pairs; COLMAP features, matches, mapping")
        database = tmp / "database.db"
        config, cam = _rig_config(rectification, pycolmap)
        reader = pycolmap.ImageReaderOptions(camera_model="PINHOLE",
                                             camera_params=",".join(f"{v:.9g}" for v in cam.params))
        pycolmap.extract_features(database, images, camera_mode=pycolmap.CameraMode.PER_FOLDER,
                                  reader_options=reader, device=pycolmap.Device.cpu)
        db = pycolmap.Database.open(database)
        try:
            pycolmap.apply_rig_config([config], db)
        finally:
            db.close()
        if sequential_overlap is None:
            pycolmap.match_exhaustive(database, device=pycolmap.Device.cpu)
        else:
            pycolmap.match_sequential(database, pairing_options=pycolmap.SequentialPairingOptions(
                overlap=sequential_overlap, quadratic_overlap=False), device=pycolmap.Device.cpu)
        options = pycolmap.IncrementalPipelineOptions(ba_refine_focal_length=False, ba_refine_principal_point=False,
                                                      ba_refine_extra_params=False, ba_refine_sensor_from_rig=False,
                                                      multiple_models=False, num_threads=2, random_seed=0)
        (tmp / "sparse").mkdir(exist_ok=True)
        models = pycolmap.incremental_mapping(database, images, tmp / "sparse", options=options)
        if not models:
            raise SfmError("COLMAP found no model: the pairs need texture and overlap with each other")
        rec = max(models.values(), key=lambda r: r.num_reg_images())
        if progress:
            progress(f"COLMAP registered {rec.num_reg_images()} images; the exact adjustment")
        return _exact_model(rec, rectification, rectified, adjust_poses, originals if refine_pixels else None)
    finally:
        pycolmap.logging.minloglevel = log_level
        if work_dir is None:
            shutil.rmtree(tmp, ignore_errors=True)


def _rect_from_world(image) -> np.ndarray:
    pose = image.cam_from_world()
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = np.array(pose.rotation.matrix()), np.array(pose.translation)
    return M


def _exact_model(rec, rectification, rectified: dict, adjust_poses: bool = True, originals=None) -> SfmModel:
    """The model in the reference pair's left camera frame from COLMAP's registration: with
    ``adjust_poses`` (the default) the poses of all pairs and the points refined together against
    their ORIGINAL pixels through the exact housings (adjustment.adjust; with ``originals``
    {(side, stem): original image path}, again after the pixels' photometric refinement), else
    (COLMAP's poses) the points seen in both images of a pair triangulated exactly in that pair and
    moved by its pose."""
    by_name = {im.name: im for im in rec.images.values() if im.has_pose}
    pairs = sorted(Path(n).stem for n in by_name if n.startswith("left/") and f"right/{Path(n).name}" in by_name)
    if len(pairs) < MIN_PAIRS:
        raise SfmError(f"COLMAP registered both images of {len(pairs)} pair(s) only; at least {MIN_PAIRS} must "
                       f"overlap (more texture, more overlap between the pairs)")
    # left camera frame from rectified left frame: X_cam = R^T X_rect + C
    vl = rectification.left
    cam_from_rect = np.eye(4)
    cam_from_rect[:3, :3], cam_from_rect[:3, 3] = vl.R.T, vl.centre_m
    rect_from_world = {stem: _rect_from_world(by_name[f"left/{stem}.png"]) for stem in pairs}
    reference = pairs[0]
    ref_from_world = cam_from_rect @ rect_from_world[reference]
    world_from_ref = np.linalg.inv(ref_from_world)
    left_from_reference = {stem: cam_from_rect @ rect_from_world[stem] @ world_from_ref for stem in pairs}
    ids = {stem: (by_name[f"left/{stem}.png"].image_id, by_name[f"right/{stem}.png"].image_id) for stem in pairs}
    side_of = {i: (stem, s) for stem, (li, ri) in ids.items() for s, i in (("left", li), ("right", ri))}
    tracks = []  # per point: {(stem, side): rectified px}
    for p in rec.points3D.values():
        seen = {}
        for el in p.track.elements:
            if el.image_id in side_of:
                seen[side_of[el.image_id]] = np.array(rec.images[el.image_id].points2D[el.point2D_idx].xy) - 0.5
        if len(seen) >= 2:
            tracks.append((seen, np.array(p.xyz)))
    if not tracks:
        raise SfmError("no scene point was seen in two of the registered images")
    errors = [p.error for p in rec.points3D.values()]
    colmap_rms = float(np.sqrt(np.mean(np.square(errors))))
    if adjust_poses:
        return _adjusted_model(rectification, rectified, pairs, left_from_reference, ref_from_world, tracks,
                               colmap_rms, originals)
    return _triangulated_model(rectification, rectified, pairs, left_from_reference, tracks, colmap_rms)


def _grey_at(rectified: dict, side: str, stem: str, px) -> int:
    image = rectified[(side, stem)]
    x, y = np.clip(np.round(px).astype(int), 0, np.array(image.shape[::-1]) - 1)
    return int(image[y, x])


def _triangulated_model(rectification, rectified, pairs, left_from_reference, tracks, colmap_rms) -> SfmModel:
    """COLMAP's poses; each point seen in both images of a pair triangulated exactly there."""
    left_px, right_px, owner, grey = [], [], [], []
    for seen, _ in tracks:
        both = [stem for stem in pairs if (stem, "left") in seen and (stem, "right") in seen]
        if not both:
            continue
        stem = both[0]
        left_px.append(seen[(stem, "left")])
        right_px.append(seen[(stem, "right")])
        owner.append(stem)
        grey.append(_grey_at(rectified, "left", stem, seen[(stem, "left")]))
    if not owner:
        raise SfmError("no scene point was seen in both images of a pair")
    tri = triangulate(rectification.rig, rectification.left.to_original(np.array(left_px)),
                      rectification.right.to_original(np.array(right_px)))
    owner, keep = np.array(owner), tri.valid
    X = np.full((len(owner), 3), np.nan)
    for stem in pairs:
        m = keep & (owner == stem)
        ref_from_left = np.linalg.inv(left_from_reference[stem])
        X[m] = tri.points[m] @ ref_from_left[:3, :3].T + ref_from_left[:3, 3]
    return SfmModel(points=X[keep], grey=np.array(grey, np.uint8)[keep], left_from_reference=left_from_reference,
                    reference=pairs[0], colmap_rms_px=colmap_rms, error_px=tri.reprojection_px[keep])


def _adjusted_model(rectification, rectified, pairs, left_from_reference, ref_from_world, tracks,
                    colmap_rms, originals=None) -> SfmModel:
    """All poses and points refined against their ORIGINAL pixels through the exact housings (with
    ``originals``, twice: again once the pixels are refined on their images); the points whose
    every observation reprojects within MAX_ERROR_PX are kept."""
    from .adjustment import ITERATIONS, Observations, adjust

    index = {stem: k for k, stem in enumerate(pairs)}
    pair, right, point, rect_px, grey = [], [], [], [], []
    for j, (seen, _) in enumerate(tracks):
        for (stem, side), px in seen.items():
            pair.append(index[stem])
            right.append(side == "right")
            point.append(j)
            rect_px.append(px)
        stem, side = next((k for k in seen if k[1] == "left"), next(iter(seen)))
        grey.append(_grey_at(rectified, side, stem, seen[(stem, side)]))
    right, rect_px = np.array(right), np.array(rect_px)
    pixels = np.empty_like(rect_px)
    pixels[~right] = rectification.left.to_original(rect_px[~right])
    pixels[right] = rectification.right.to_original(rect_px[right])
    points0 = np.array([xyz for _, xyz in tracks]) @ ref_from_world[:3, :3].T + ref_from_world[:3, 3]
    obs = Observations(np.array(pair), right, np.array(point), pixels)
    fit = adjust(rectification.rig, obs, np.array([left_from_reference[s] for s in pairs]), points0,
                 iterations=ITERATIONS if originals is None else BEFORE_REFINEMENT_ITERATIONS)
    sigma_factor = np.ones(len(pairs))
    if originals is not None:
        from .tracks import shared_pixel_factors

        obs, fit = _refined_fit(rectification.rig, obs, fit, pairs, originals)
        sigma_factor = shared_pixel_factors(obs, len(pairs))  # refined observations of nearby points share pixels
    worst = np.zeros(len(tracks))
    np.maximum.at(worst, obs.point, np.nan_to_num(fit.errors_px, nan=np.inf))
    keep = (worst < MAX_ERROR_PX) & (np.bincount(obs.point, minlength=len(tracks)) >= 2)
    if not keep.any():
        raise SfmError("the exact adjustment left no point within "
                       f"{MAX_ERROR_PX:g} px of its pixels: the calibration does not fit these images")
    return SfmModel(points=fit.points[keep], grey=np.array(grey, np.uint8)[keep],
                    left_from_reference={s: fit.poses[k] for k, s in enumerate(pairs)}, reference=pairs[0],
                    colmap_rms_px=colmap_rms, error_px=worst[keep], adjusted_rms_px=fit.rms_px,
                    pose_sigma={s: fit.pose_sigma[k] * sigma_factor[k] for k, s in enumerate(pairs)})


def _refined_fit(rig, obs, fit, pairs, originals) -> tuple:
    """The observations moved onto their reference patches (tracks.refine_observations), without
    those not found there (and those of points then seen once), and the adjustment from ``fit``
    again."""
    from .adjustment import Observations, adjust
    from .tracks import refine_observations

    refined, left_out = refine_observations(
        rig, obs, fit.poses, fit.points,
        lambda pair, right: load_grey(originals[("right" if right else "left", pairs[pair])]))
    keep = ~left_out
    keep &= (np.bincount(obs.point[keep], minlength=len(fit.points)) >= 2)[obs.point]  # a point needs two views
    refined = Observations(obs.pair[keep], obs.right[keep], obs.point[keep], refined.pixels[keep])
    return refined, adjust(rig, refined, fit.poses, fit.points)


def prepare_model_folder(out, *, keep_colmap: bool = False, overwrite: bool = False) -> Path | None:
    """Make the output folder ``out`` of :func:`write_model` (and, with ``keep_colmap``, an empty
    ``out``/colmap/ for COLMAP's workspace), refusing earlier outputs there unless ``overwrite``;
    returns the ``work_dir`` to give :func:`reconstruct_set` (None: a temporary one)."""
    out = Path(out)
    outputs = [out / "points.ply", out / "poses.json"] + ([out / "colmap"] if keep_colmap else [])
    if not overwrite and any(p.exists() for p in outputs):
        raise OutputExistsError(f"{out}: earlier outputs exist (points.ply, poses.json or colmap/); choose another "
                                f"folder or allow overwriting")
    prepare_output_folder(out)
    if keep_colmap and (out / "colmap").exists():
        shutil.rmtree(out / "colmap")
    return out / "colmap" if keep_colmap else None


def write_model(model: SfmModel, out, *, overwrite: bool = False) -> tuple[Path, Path]:
    """``out``/points.ply (the points, metres, the reference pair's left camera frame, with their grey)
    and ``out``/poses.json (schema 1, kind ``uw_stereo.sfm_poses``: the reference pair, each registered
    pair's 4x4 ``left_from_reference``, the point count, COLMAP's RMS and the exact adjustment's RMS in
    px); returns both paths."""
    import json

    from ..io.files import atomic_write_text
    from ..io.ply import write_ply

    out = Path(out)
    write_ply(out / "points.ply", model.points, model.grey, overwrite=overwrite)
    poses = {"schema_version": 1, "kind": "uw_stereo.sfm_poses", "reference_pair": model.reference,
             "frame": "metres, the reference pair's left camera frame",
             "left_from_reference": {k: v.tolist() for k, v in model.left_from_reference.items()},
             "points": len(model.points), "colmap_rms_px": model.colmap_rms_px,
             "adjusted_rms_px": None if np.isnan(model.adjusted_rms_px) else model.adjusted_rms_px,
             "pose_sigma": {k: {"rotation_deg": float(np.degrees(np.linalg.norm(v[:3]))),
                                "translation_mm": float(np.linalg.norm(v[3:]) * 1e3)}
                            for k, v in model.pose_sigma.items()}}
    atomic_write_text(out / "poses.json", json.dumps(poses, indent=1) + "\n", overwrite=overwrite)
    return out / "points.ply", out / "poses.json"
