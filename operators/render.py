"""Rendering stereo sets with Cycles: each camera with its own image size and pixel aspect, only its
own port visible, lens distortion applied as an exact post-render remap, files written atomically,
and ground_truth.json beside the images.

Stereo-set folder layout: ``left/NNNN.png``, ``right/NNNN.png`` (same names) and
``ground_truth.json`` (the rig, the target, every pose and every target point in the left camera
frame with its exact projections).
"""

from __future__ import annotations

import json
from pathlib import Path

import bpy

from ..uw_stereo_addon import StereoRig, UWStereoError
from ..uw_stereo_addon.geometry.poses import Pose
from ..uw_stereo_addon.imaging.synthetic import distortion_canvas
from ..uw_stereo_addon.io.files import OutputExistsError, atomic_output_path, atomic_write_text
from .blender_camera import apply_render_settings, blender_intrinsics
from .names import LEFT_CAMERA, SIDES, WORLD, camera, port
from .node_trees import node_tree
from .scene_builder import place_target

GROUND_TRUTH_SCHEMA = 1


def gpu_available() -> bool:
    """True if Cycles sees a GPU compute device (CUDA, OptiX, HIP, Metal or oneAPI); then that
    device type is selected in the Cycles preferences, otherwise they are left as they were."""
    prefs = bpy.context.preferences.addons["cycles"].preferences
    before = prefs.compute_device_type
    for kind in ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI"):
        try:
            prefs.compute_device_type = kind
        except TypeError:
            continue
        prefs.get_devices()
        if any(d.type == kind for d in prefs.devices):
            for d in prefs.devices:
                d.use = d.type == kind
            return True
    prefs.compute_device_type = before
    return False


def configure_cycles(scene, *, samples: int = 16, seed: int = 0, device: str = 'CPU') -> str:
    """Cycles settings for geometric ground truth: pure refraction paths, no denoising, box pixel
    filter, Standard view transform, no dithering, black world. ``device``: 'CPU', 'GPU' or 'AUTO' (GPU when
    available). Returns the device used."""
    scene.render.engine = 'CYCLES'
    cyc = scene.cycles
    use_gpu = device in ('GPU', 'AUTO') and gpu_available()
    if device == 'GPU' and not use_gpu:
        raise UWStereoError("no GPU is available to Cycles on this machine; render on the CPU")
    cyc.device = 'GPU' if use_gpu else 'CPU'
    cyc.samples = samples
    cyc.seed = seed
    cyc.use_animated_seed = False
    cyc.use_denoising = False
    cyc.use_adaptive_sampling = False
    cyc.max_bounces = 8
    cyc.transmission_bounces = 8
    cyc.diffuse_bounces = 2
    cyc.glossy_bounces = 2
    cyc.transparent_max_bounces = 8
    cyc.pixel_filter_type = 'BOX'
    cyc.filter_width = 1.0
    scene.view_settings.view_transform = 'Standard'
    scene.view_settings.look = 'None'
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.dither_intensity = 0.0  # no noise added when quantising to 8 bits
    if scene.world is None:
        scene.world = bpy.data.worlds.new(WORLD)
    background = node_tree(scene.world).nodes.get("Background")
    if background is not None:
        background.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    image = scene.render.image_settings
    image.file_format = 'PNG'
    image.color_mode = 'RGB'
    image.color_depth = '8'
    return cyc.device


def _port_objects(side: str):
    return [o for o in (bpy.data.objects.get(port(side, "Inner")), bpy.data.objects.get(port(side, "Outer")))
            if o is not None]


def _render_to(scene, path: Path) -> None:
    scene.render.filepath = str(path)
    scene.render.use_file_extension = False
    bpy.ops.render.render(write_still=True)
    if not path.is_file():
        raise UWStereoError(f"Cycles did not write {path}")


def render_view(scene, side: str, pinhole, path: Path) -> None:
    """Render camera ``side`` ('Left'/'Right') of the rig to ``path`` (PNG), atomically."""
    import cv2

    cam_obj = bpy.data.objects[camera(side)]
    other = [o for s in SIDES if s != side for o in _port_objects(s)]
    saved_hide = [o.hide_render for o in other]
    cam = cam_obj.data
    saved_cam = (cam.lens, cam.shift_x, cam.shift_y)
    try:
        for o in other:
            o.hide_render = True
        scene.camera = cam_obj
        # the caller decided about existing files; atomic: a cancelled render leaves no half image
        with atomic_output_path(path, overwrite=True) as tmp:
            if pinhole.has_distortion:
                canvas, map_x, map_y = distortion_canvas(pinhole)
                settings = blender_intrinsics(pinhole, canvas)
                cam.lens, cam.shift_x, cam.shift_y = settings["lens"], settings["shift_x"], settings["shift_y"]
                apply_render_settings(scene, settings)
                _render_to(scene, tmp)
                image = cv2.imread(str(tmp), cv2.IMREAD_UNCHANGED)
                distorted = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
                if not cv2.imwrite(str(tmp), distorted):
                    raise UWStereoError(f"could not write {tmp}")
            else:
                apply_render_settings(scene, blender_intrinsics(pinhole))
                _render_to(scene, tmp)
    finally:
        for o, h in zip(other, saved_hide):
            o.hide_render = h
        cam.lens, cam.shift_x, cam.shift_y = saved_cam


def _json_pixels(projection) -> list:
    """Pixels as lists, None where the point is not imaged."""
    return [p.tolist() if ok else None for p, ok in zip(projection.pixels, projection.valid)]


def ground_truth(rig: StereoRig, target, poses: list[Pose], names: list[str], render_info: dict) -> dict:
    """The ground-truth record of a rendered set (see the module docstring)."""
    images = []
    for name, pose in zip(names, poses):
        X = pose.apply(target.points)
        left = rig.left.project(X)
        right = rig.right.project(rig.right_from_left(X))
        images.append({"name": name, "left_from_target": pose.to_dict(), "points_left_m": X.tolist(),
                       "pixels_left": _json_pixels(left), "pixels_right": _json_pixels(right),
                       "visible_left": left.valid.tolist(), "visible_right": right.valid.tolist()})
    return {"schema_version": GROUND_TRUTH_SCHEMA, "kind": "uw_stereo.ground_truth", "rig": rig.to_dict(),
            "target": target.to_dict(), "render": render_info, "images": images}


def iter_render_set(scene, rig: StereoRig, target_obj, target, poses: list[Pose], out_dir, *,
                    overwrite: bool = False, render_info: dict | None = None):
    """Render every pose for both cameras into the stereo-set folder ``out_dir``; a generator that
    yields (done, total, message) after each image, so a modal operator can show progress and
    cancel. Existing images are never replaced unless ``overwrite``."""
    out = Path(out_dir)
    if not out.parent.is_dir():
        raise UWStereoError(f"{out.parent}: the folder to write the stereo set into does not exist")
    names = [f"{k:04d}.png" for k in range(len(poses))]
    clashes = [out / sub / n for sub in ("left", "right") for n in names if (out / sub / n).exists()]
    if (out / "ground_truth.json").exists():
        clashes.append(out / "ground_truth.json")
    if clashes and not overwrite:
        raise OutputExistsError(f"{clashes[0]} (and {len(clashes) - 1} more) already exist; choose another "
                                f"folder or allow overwriting")
    for sub in ("left", "right"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    # a cancelled run must not leave the previous run's ground truth beside the new images
    (out / "ground_truth.json").unlink(missing_ok=True)
    total = 2 * len(poses)
    done = 0
    try:
        for name, pose in zip(names, poses):
            place_target(target_obj, pose)
            for side, cam in zip(SIDES, (rig.left, rig.right)):
                render_view(scene, side, cam.pinhole, out / side.lower() / name)
                done += 1
                yield done, total, f"{side.lower()}/{name}"
    finally:  # also on cancel (GeneratorExit) or error: the scene shows the left camera again
        apply_render_settings(scene, blender_intrinsics(rig.left.pinhole))
        scene.camera = bpy.data.objects[LEFT_CAMERA]
    record = ground_truth(rig, target, poses, names, render_info or {})
    atomic_write_text(out / "ground_truth.json", json.dumps(record, indent=1, allow_nan=False) + "\n",
                      overwrite=True)
