"""One model of each set of a survey, once its pairs are done: the pairs registered together (COLMAP
on the rectified views, then the exact adjustment of every pair's pose and every point against the
original pixels, refined on the images: reconstruction.sfm), and every pair's dense surface moved
into that model, in Blender's Z-up world. With survey.json's ``"model": "joined"``, one model of
all the sets' pairs together instead (sets that continue or overlap each other: a transect's
video chapters, two passes over one site), named JOINED.

``out``/model/<set>/ (written as one step: a set whose folder is there is finished and skipped on
a rerun) holds
- points.ply, poses.json: the model (sfm.write_model: the reference pair's left camera frame);
- merged_points.ply: every registered pair's surface points, Z-up world (metres; the world is the
  reference pair's left camera frame turned by geometry.world.world_from_rig);
- merged_mesh.ply: every registered pair's surface, each decimated to at most MESH_POINTS_PER_PAIR
  vertices, in one mesh (Z-up world; the pairs' overlaps are kept side by side);
- fused_mesh.ply: those decimated surfaces fused into one (screened Poisson over their vertices, each
  with its surface's normal: reconstruction.meshing.poisson; octree cells of about FUSED_CELL_M;
  where pairs overlap, one surface through them all; Z-up world);
- model.json: what was registered, what was not and why, the adjustment's RMS, each pair's pose
  1-sigma (a joined model names its pairs <set>/<pair>).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from ..geometry.world import to_world
from ..io.files import MANIFEST as FINISHED
from ..io.files import atomic_write_text, folder_transaction, prepare_output_folder
from .folder import JOINED, PairTask, Survey
from .pairs import is_done, pair_outputs

#: from this many pairs on, COLMAP matches each pair with its SEQUENTIAL_OVERLAP successors only
SEQUENTIAL_FROM = 30
SEQUENTIAL_OVERLAP = 10
#: each pair's surface in the merged mesh: at most this many vertices (vertex clustering)
MESH_POINTS_PER_PAIR = 20000
#: the fused mesh's Poisson octree: cells of about this size (m), its depth between these
FUSED_CELL_M = 0.002
FUSED_DEPTHS = (6, 12)
#: Poisson's trim of the fused mesh (reconstruction.meshing.watertight)
FUSED_TRIM = 5.0
#: the fused mesh from at most this many of the merged mesh's vertices (a long survey: every k-th)
FUSED_POINTS = 5_000_000


def model_folder(out, set_name: str) -> Path:
    return Path(out) / "model" / set_name


def set_models(survey: Survey, out, tasks: list[PairTask], progress=print) -> list[dict]:
    """The model of every set of ``tasks``, or (``survey.model`` "joined") the one model of them all
    named JOINED (each model's model.json contents, with its ``set``); a set with fewer than two
    finished pairs, or one COLMAP cannot register, gets an ``error`` instead."""
    out = Path(out)
    joined = survey.model == "joined"
    groups = {JOINED: tasks} if joined else {name: [t for t in tasks if t.set == name]
                                             for name in dict.fromkeys(t.set for t in tasks)}
    results = []
    for name, members in groups.items():
        folder = model_folder(out, name)
        if (folder / FINISHED).is_file():
            results.append(json.loads((folder / "model.json").read_text(encoding="utf-8")))
            continue
        done = [t for t in members if is_done(out, t)]
        if len(done) < 2:
            results.append({"set": name, "error": f"{len(done)} finished pair(s): a model needs at least 2"})
            continue
        progress(f"set {name}: one model of its {len(done)} pairs")
        try:
            results.append(_set_model(survey, out, name, done, progress, joined))
        except UWStereoError as e:
            results.append({"set": name, "error": str(e)})
            progress(f"set {name}: no model ({e})")
    return results


def _in_world(points_left: np.ndarray, left_from_reference: np.ndarray) -> np.ndarray:
    """A pair's left-camera-frame points (N, 3) m in the model's Z-up world (X_left = R X_ref + t)."""
    R, t = left_from_reference[:3, :3], left_from_reference[:3, 3]
    return to_world((points_left - t) @ R)


def _fused(vertices: np.ndarray, normals: np.ndarray, grey: np.ndarray) -> tuple:
    """The merged mesh's ``vertices`` (N, 3) m with their ``normals`` and ``grey`` fused into one
    surface (at most FUSED_POINTS of them, evenly over the pairs): ((points, faces, grey) or None,
    what model.json says of it)."""
    from ..reconstruction.meshing import poisson

    oriented = np.flatnonzero(np.all(np.isfinite(normals), axis=1))
    oriented = oriented[::max(1, -(-len(oriented) // FUSED_POINTS))]
    extent = float(np.max(np.ptp(vertices[oriented], axis=0))) if len(oriented) else 0.0
    depth = int(np.clip(np.ceil(np.log2(max(extent, FUSED_CELL_M) / FUSED_CELL_M)), *FUSED_DEPTHS))
    try:
        fused = poisson(vertices[oriented], normals[oriented], grey[oriented], depth=depth, trim=FUSED_TRIM)
    except (UWStereoError, MemoryError, OSError) as e:  # the model and the merged files stand without it
        return None, {"error": str(e)}
    return fused, {"vertices": len(fused[0]), "faces": len(fused[1]), "poisson_depth": depth,
                   "cell_mm": extent / 2**depth * 1e3}


def _set_model(survey: Survey, out: Path, name: str, done: list[PairTask], progress, joined: bool = False) -> dict:
    from ..imaging.imagesets import StereoSet
    from ..io.ply import read_surface, write_ply
    from ..reconstruction.decimation import decimate
    from ..reconstruction.refinement import NORMAL_RINGS, vertex_normals
    from ..reconstruction.sfm import reconstruct_set, write_model

    # each pair's image name in the model and in model.json. COLMAP's sequential matching takes the images in
    # the order of their names: a joined model's names start with their set's place in the survey (which also
    # keeps sets that name their pairs alike apart)
    place = {name: k for k, name in enumerate(dict.fromkeys(t.set for t in done))}
    key = (lambda t: f"{place[t.set]:03d}_{t.set}_{t.stem}") if joined else (lambda t: t.stem)
    label = (lambda t: f"{t.set}/{t.pair}") if joined else (lambda t: t.pair)
    stereo_set = StereoSet(names=tuple(key(t) + Path(t.pair).suffix for t in done),
                           left_paths=tuple(Path(t.left) for t in done), right_paths=tuple(Path(t.right) for t in done),
                           image_size=tuple(survey.rig.left.image_size))
    overlap = SEQUENTIAL_OVERLAP if len(done) >= SEQUENTIAL_FROM else None
    model = reconstruct_set(survey.rig, stereo_set, survey.range_m, progress=progress, sequential_overlap=overlap)
    by_stem = {key(t): t for t in done}
    clouds, greys, meshes = [], [], []
    offset = 0
    for stem, M in model.left_from_reference.items():
        surface = read_surface(pair_outputs(out, by_stem[stem])[0])
        clouds.append(_in_world(surface.points, M))
        greys.append(surface.grey)
        light = decimate(surface.points, surface.faces, MESH_POINTS_PER_PAIR)  # in the pair's frame: the normals
        normals = vertex_normals(light.points, light.faces, rings=NORMAL_RINGS)  # face its camera there
        meshes.append((_in_world(light.points, M), light.mean_of(surface.grey.astype(float)), light.faces + offset,
                       to_world(normals @ M[:3, :3])))
        offset += len(light.points)
    vertices = np.concatenate([m[0] for m in meshes])
    grey = np.clip(np.round(np.concatenate([m[1] for m in meshes])), 0, 255).astype(np.uint8)
    fused, fused_summary = _fused(vertices, np.concatenate([m[3] for m in meshes]), grey)
    frame = "Z-up world (the reference pair's left camera frame turned by world_from_rig)"
    summary = {"set": name, "reference_pair": label(by_stem[model.reference]), "pairs": len(done),
               "registered": sorted(label(by_stem[s]) for s in model.left_from_reference),
               "not_registered": sorted(label(t) for t in done if key(t) not in model.left_from_reference),
               "model_points": len(model.points), "merged_points": int(sum(len(c) for c in clouds)),
               "fused_mesh": fused_summary,
               "adjusted_rms_px": model.adjusted_rms_px, "matching": "sequential" if overlap else "exhaustive",
               "pose_sigma_mm": {label(by_stem[s]): float(np.linalg.norm(v[3:]) * 1e3)
                                 for s, v in model.pose_sigma.items()}}
    prepare_output_folder(model_folder(out, name).parent)
    with folder_transaction(model_folder(out, name), job="survey-model") as work:
        write_model(model, work)
        write_ply(work / "merged_points.ply", np.concatenate(clouds), np.concatenate(greys), frame=frame)
        write_ply(work / "merged_mesh.ply", vertices, grey, np.concatenate([m[2] for m in meshes]), frame=frame)
        if fused is not None:
            write_ply(work / "fused_mesh.ply", fused[0], fused[2], fused[1], frame=frame)
        atomic_write_text(work / "model.json", json.dumps(summary, indent=1, sort_keys=True) + "\n")
    progress(f"set {name}: {len(model.left_from_reference)} of {len(done)} pairs in one model, "
             f"{summary['merged_points']} surface points merged (RMS {model.adjusted_rms_px:.3f} px)")
    return summary
