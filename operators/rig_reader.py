"""Bridge: the StereoRig back from the virtual housing rig in the scene (rig_builder), after the
user moved or edited it.

Blender stores transforms and camera settings in float32. The exact rig (doubles) is kept as JSON
in the custom property ``uw_stereo_rig`` of "UW Rig"; :func:`read_rig` rebuilds the rig from what
Blender will actually render and returns the exact stored values where the two agree to float32
precision, and the scene's values (with a list of the differences) where the user changed them.
"""

from __future__ import annotations

import json

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon import FlatPort, RefractiveCamera, RigFileError, StereoRig
from ..uw_stereo_addon.geometry.dome import DomePort
from ..uw_stereo_addon.geometry.interface import FlatInterface
from ..uw_stereo_addon.geometry.poses import nearest_rotation
from .blender_camera import CV_FROM_BLENDER_CAM, pinhole_from_blender
from .errors import RigBuildError
from .names import SIDES, camera, frame, port
from .rig_builder import RIG_PROPERTY

# relative float32 agreement accepted between a stored exact value and Blender's copy
FLOAT32_TOLERANCE = 1e-6


def _np(m: Matrix) -> np.ndarray:
    return np.array([list(row) for row in m], dtype=float)


def _local(obj) -> np.ndarray:
    """The object's transform relative to its parent, from its current location/rotation/scale
    (matrix_local is only refreshed by a depsgraph update)."""
    return _np(obj.matrix_parent_inverse @ obj.matrix_basis)


def _close(a, b, scale=1.0) -> bool:
    return bool(np.all(np.abs(np.asarray(a, float) - np.asarray(b, float)) <= FLOAT32_TOLERANCE * scale))


def _stored_rig(root) -> StereoRig | None:
    """The exact rig kept on the rig object, or None."""
    if RIG_PROPERTY not in root:
        return None
    try:
        return StereoRig.from_dict(json.loads(root[RIG_PROPERTY]))
    except json.JSONDecodeError:
        raise RigFileError(f"'{root.name}': its stored rig ({RIG_PROPERTY}) is damaged; build the rig again") from None


def read_rig(root) -> tuple[StereoRig, list[str]]:
    """The StereoRig that the scene renders, and the differences from the exact stored rig (empty
    when the scene was not changed; the stored doubles are then returned exactly)."""
    scene_rig, diffs = read_rig_from_blender_data(root)
    stored = _stored_rig(root)
    if stored is None:
        return scene_rig, diffs + ["no exact rig is stored on the rig object: values are Blender's float32 ones"]
    diffs += _differences(stored.to_dict(), scene_rig.to_dict())
    return (stored, diffs) if not diffs else (scene_rig, diffs)


def _refraction_ior(obj) -> float:
    node = obj.active_material.node_tree.nodes.get("Refraction BSDF") if obj.active_material else None
    if node is None:
        raise RigBuildError(f"'{obj.name}': its material is no longer the rig's Refraction BSDF; build the rig again")
    return float(node.inputs["IOR"].default_value)


def _read_port(side: str, local_inner: np.ndarray, local_outer: np.ndarray, inner, outer) -> FlatPort:
    n = -local_inner[:3, 2] / np.linalg.norm(local_inner[:3, 2])
    n_outer = -local_outer[:3, 2] / np.linalg.norm(local_outer[:3, 2])
    if np.degrees(np.arccos(np.clip(n @ n_outer, -1.0, 1.0))) > 1e-4:
        raise RigBuildError(f"{side.lower()} port: its two glass surfaces are no longer parallel; a wedge "
                            f"port cannot be modelled (rotate '{frame(side)}' to tilt the whole port)")
    n_air, n_glass, n_water = inner["uw_index_m"]
    ior_in, ior_out = _refraction_ior(inner), _refraction_ior(outer)
    if not _close(ior_in, n_glass / n_air, 2.0) or not _close(ior_out, n_water / n_glass, 2.0):
        n_glass = ior_in * n_air  # the user changed the materials: they are what renders
        n_water = ior_out * n_glass
    d_in, d_out = float(local_inner[:3, 3] @ n), float(local_outer[:3, 3] @ n)
    return FlatPort(normal=n / np.linalg.norm(n), interface_distance_m=d_in, glass_thickness_m=d_out - d_in,
                    n_air=n_air, n_glass=n_glass, n_water=n_water)


def _read_dome(side: str, local_inner: np.ndarray, local_outer: np.ndarray, inner, outer) -> DomePort:
    centre = local_inner[:3, 3]
    if not (_close(local_inner[:3, :3], np.eye(3)) and _close(local_outer[:3, :3], np.eye(3))
            and _close(local_outer[:3, 3], centre, 0.01)):
        raise RigBuildError(f"{side.lower()} dome: its caps were rotated, scaled or moved apart; a dome is two "
                            f"concentric spheres (move or rotate '{frame(side)}' to move the whole housing)")
    n_air, n_glass, n_water = inner["uw_index_m"]
    ior_in, ior_out = _refraction_ior(inner), _refraction_ior(outer)
    if not _close(ior_in, n_air / n_glass, 2.0) or not _close(ior_out, n_glass / n_water, 2.0):
        n_glass = n_air / ior_in  # the user changed the materials: they are what renders (hit from inside)
        n_water = n_glass / ior_out
    r_in, r_out = float(inner["uw_dome_radius_m"]), float(outer["uw_dome_radius_m"])
    return DomePort(centre_m=centre, inner_radius_m=r_in, glass_thickness_m=r_out - r_in, n_air=n_air,
                    n_glass=n_glass, n_water=n_water)


def _interface_of(left_port: FlatPort) -> FlatInterface:
    """The shared interface whose left-camera port (the rig frame is the left camera's) is ``left_port``."""
    p = left_port
    return FlatInterface(normal=p.normal, distance_m=p.interface_distance_m, glass_thickness_m=p.glass_thickness_m,
                         n_air=p.n_air, n_glass=p.n_glass, n_water=p.n_water)


def read_rig_from_blender_data(root) -> tuple[StereoRig, list[str]]:
    """The StereoRig rebuilt from Blender's own (float32) data: camera settings, object transforms
    and glass IORs. Edits that no StereoRig can describe raise RigBuildError."""
    objects = bpy.data.objects
    cams, frames = [], []
    for side in SIDES:
        side_frame = objects.get(frame(side))
        cam_obj = objects.get(camera(side))
        if side_frame is None or cam_obj is None or side_frame.parent != root or cam_obj.parent != side_frame:
            raise RigBuildError(f"the rig under '{root.name}' is incomplete: '{frame(side)}' with its camera "
                                f"'{camera(side)}' is missing or re-parented; build the rig again")
        if not all(key in cam_obj for key in ("uw_image_size", "uw_pixel_aspect", "uw_distortion")):
            raise RigBuildError(f"'{cam_obj.name}' lost its uw_* properties; build the rig again")
        local = _local(cam_obj)
        if not _close(local[:3, :3], CV_FROM_BLENDER_CAM) or not _close(local[:3, 3], 0.0):
            raise RigBuildError(f"'{cam_obj.name}' was moved inside its frame, which would move it away from its "
                                f"port; move or rotate '{frame(side)}' instead")
        pinhole = pinhole_from_blender(cam_obj.data, tuple(cam_obj["uw_image_size"]),
                                       tuple(cam_obj["uw_pixel_aspect"]), list(cam_obj["uw_distortion"]))
        inner, outer = objects.get(port(side, "Inner")), objects.get(port(side, "Outer"))
        found = None
        if inner is not None and outer is not None:
            read = _read_dome if "uw_dome_radius_m" in inner else _read_port
            found = read(side, _local(inner), _local(outer), inner, outer)
        cams.append(RefractiveCamera(pinhole=pinhole, port=found))
        frames.append(_local(side_frame))
    left_from_right = np.linalg.inv(frames[0]) @ frames[1]
    R = nearest_rotation(left_from_right[:3, :3]).T  # float32 matrices: orthonormal to ~1e-7 only
    T = -R @ left_from_right[:3, 3]
    stored = _stored_rig(root)
    metadata = stored.metadata if stored else {}
    if stored is None or stored.interface is None or cams[0].port is None:
        return StereoRig(left=cams[0], right=cams[1], R=R, T=T, metadata=metadata), []
    # a shared interface: the left camera's glass is the interface, and the right one's must lie in it
    rig = StereoRig(left=cams[0], right=cams[1], R=R, T=T, metadata=metadata, interface=_interface_of(cams[0].port))
    right = cams[1].port.to_dict() if cams[1].port is not None else None
    diffs = [f"right camera's glass is not in the shared interface's plane ({d})"
             for d in _differences(rig.right.port.to_dict(), right, "right.port")]
    return rig, diffs


def _differences(a, b, path="") -> list[str]:
    """Fields of two rig dicts that differ by more than float32 precision (relative FLOAT32_TOLERANCE)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{path}.{k}".lstrip("."))]
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        try:
            x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        except (TypeError, ValueError):  # not numbers (e.g. the covariance's parameter names): equal or not
            return [] if a == b else [f"{path}: stored {a}, scene {b}"]
        if x.shape == y.shape and np.all(np.abs(x - y) <= FLOAT32_TOLERANCE * np.maximum(1.0, np.abs(x))):
            return []
        return [f"{path}: stored {a}, scene {b}"]
    if isinstance(a, float) or isinstance(b, float):
        if a is not None and b is not None and abs(a - b) <= FLOAT32_TOLERANCE * max(1.0, abs(a)):
            return []
    elif a == b:
        return []
    return [f"{path}: stored {a}, scene {b}"]
