"""Bridge: a StereoRig <-> a virtual housing rig in the Blender scene (cameras, glass ports, water).

Layout of what :func:`build_rig` creates (all in the collection "UW Stereo Rig"):

- "UW Rig": an empty whose local frame IS the rig frame (the left camera's OpenCV frame: x right,
  y down, z forward); move it to move everything;
- "UW Left Frame" / "UW Right Frame": empties in that camera's OpenCV frame (children of "UW Rig");
- "UW Left Camera" / "UW Right Camera": Blender cameras (children of their frame; Blender cameras
  look down -z with +y up, hence the local rotation diag(1, -1, -1));
- "UW Left Port Inner/Outer", ...: the two glass surfaces of each flat port (children of the frame),
  planes whose normals face the camera, with pure Refraction BSDFs of relative IOR n_glass / n_air
  (inner) and n_water / n_glass (outer): Cycles has no nested dielectrics;
- "UW Water": the water region in front of the ports, a box (shown as a wire frame, rendered only
  when water.set_water_medium gives it absorption and scattering).

Blender stores transforms and camera settings in float32. The exact rig (doubles) is kept as JSON
in the custom property ``uw_stereo_rig`` of "UW Rig"; :func:`read_rig` rebuilds the rig from what
Blender will actually render and returns the exact stored values where the two agree to float32
precision, and the scene's values (with a list of the differences) where the user changed them.

Per-camera render settings (image size, pixel aspect) cannot live on a Blender camera (they are
the scene's): they are custom properties of the camera object (``uw_image_size``,
``uw_pixel_aspect``, with the lens distortion ``uw_distortion`` that Blender cannot render), applied
by the renderer per camera.
"""

from __future__ import annotations

import json

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon import FlatPort, PinholeCamera, RefractiveCamera, RigFileError, StereoRig, UWStereoError
from .node_trees import node_tree

COLLECTION = "UW Stereo Rig"
ROOT = "UW Rig"
SIDES = ("Left", "Right")
SENSOR_WIDTH_MM = 36.0
CV_FROM_BLENDER_CAM = np.diag([1.0, -1.0, -1.0])  # same matrix both ways
RIG_PROPERTY = "uw_stereo_rig"
# relative float32 agreement accepted between a stored exact value and Blender's copy
FLOAT32_TOLERANCE = 1e-6


class RigBuildError(UWStereoError):
    """The rig cannot be represented in Blender, or the scene already holds one."""


# ---------------------------------------------------------------------- intrinsics <-> Blender camera
MIN_PORT_DISTANCE_M = 0.0005


def check_representable(rig: StereoRig) -> None:
    """Raise :class:`RigBuildError` for what a Blender camera cannot render."""
    for side, cam in zip(SIDES, (rig.left, rig.right)):
        if cam.pinhole.skew != 0:
            raise RigBuildError(
                f"{side.lower()} camera: K has skew {cam.pinhole.skew:g} px; Blender cameras cannot "
                f"render skew. Set it to zero and recalibrate")
        if cam.port is not None and cam.port.interface_distance_m < MIN_PORT_DISTANCE_M:
            raise RigBuildError(
                f"{side.lower()} camera: the port is {cam.port.interface_distance_m * 1e3:g} mm from the centre "
                f"of projection; Blender cannot render glass closer than {MIN_PORT_DISTANCE_M * 1e3:g} mm "
                f"(camera rays start there)")


def blender_intrinsics(pinhole: PinholeCamera, canvas=None) -> dict:
    """Blender camera and render settings that reproduce ``pinhole`` exactly (without its
    distortion) on a canvas ``(width, height, x0, y0)`` px: an image of that size whose top-left
    pixel centre is the pixel (x0, y0) of the camera's image (default: the image itself).

    Blender (sensor fit HORIZONTAL, sensor width w_s): fx = lens * W / w_s; pixel aspect
    a_y / a_x = fx / fy; the optical axis hits the OpenCV pixel ((W - 1) / 2 - shift_x W,
    (H - 1) / 2 + shift_y W fy / fx).
    """
    W, H, x0, y0 = canvas if canvas is not None else (*pinhole.image_size, 0.0, 0.0)
    fx, fy, cx, cy = pinhole.fx, pinhole.fy, pinhole.cx - x0, pinhole.cy - y0
    ycor = fx / fy
    aspect_x, aspect_y = (1.0, ycor) if ycor >= 1 else (1.0 / ycor, 1.0)
    return {
        "lens": fx * SENSOR_WIDTH_MM / W,
        "sensor_width": SENSOR_WIDTH_MM,
        "shift_x": ((W - 1) / 2 - cx) / W,
        "shift_y": (cy - (H - 1) / 2) * ycor / W,
        "resolution": (int(W), int(H)),
        "pixel_aspect": (aspect_x, aspect_y),
    }


def pinhole_from_blender(cam_data, resolution, pixel_aspect, dist) -> PinholeCamera:
    """Inverse of :func:`blender_intrinsics` for a camera with sensor fit HORIZONTAL."""
    if cam_data.sensor_fit != 'HORIZONTAL' or cam_data.type != 'PERSP':
        raise RigBuildError(f"camera '{cam_data.name}': expected a perspective camera with sensor fit "
                            f"Horizontal (as the rig builder makes it)")
    W, H = resolution
    fx = cam_data.lens * W / cam_data.sensor_width
    ycor = pixel_aspect[1] / pixel_aspect[0]
    fy = fx / ycor
    cx = (W - 1) / 2 - cam_data.shift_x * W
    cy = (H - 1) / 2 + cam_data.shift_y * W / ycor
    return PinholeCamera(K=[[fx, 0, cx], [0, fy, cy], [0, 0, 1]], image_size=(W, H), dist=dist)


# ---------------------------------------------------------------------- objects
def _matrix(a: np.ndarray) -> Matrix:
    return Matrix([list(map(float, row)) for row in a])


def _homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return M


def _port_plane_matrix(normal: np.ndarray, distance: float, half_size: float) -> np.ndarray:
    """Local matrix (camera OpenCV frame) of a unit plane: centred on the axis point distance * n,
    its +z (the mesh normal) facing the camera (-n), scaled to 2 * half_size across."""
    z = -normal
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    M = _homogeneous(np.stack([x, y, z], axis=1) * half_size, normal * distance)
    return M


def port_half_sizes(cam: RefractiveCamera, margin: float = 1.25) -> tuple[float, float]:
    """Half-widths (m) of square inner and outer port surfaces that cover the camera's whole field
    of view with a margin (from the rays of the image border)."""
    w, h = cam.image_size
    u, v = np.linspace(-0.5, w - 0.5, 64), np.linspace(-0.5, h - 0.5, 48)
    border = np.concatenate([np.stack([u, np.full_like(u, -0.5)], -1), np.stack([u, np.full_like(u, h - 0.5)], -1),
                             np.stack([np.full_like(v, -0.5), v], -1), np.stack([np.full_like(v, w - 0.5), v], -1)])
    port = cam.port
    n = port.normal
    air = cam.pinhole.backproject(border)
    inner = air * (port.interface_distance_m / (air @ n))[:, None]
    outer = cam.backproject(border).origins

    def half(points):
        radial = points - (points @ n)[:, None] * n  # in the plane: a square of this half-width covers it
        return float(np.linalg.norm(radial, axis=1).max()) * margin + 0.005

    return half(inner), half(outer)


def _refraction_material(name: str, ior: float) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    tree = node_tree(mat)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    bsdf = nodes.new("ShaderNodeBsdfRefraction")
    bsdf.distribution = 'GGX'
    bsdf.inputs["Roughness"].default_value = 0.0
    bsdf.inputs["IOR"].default_value = ior
    bsdf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def _unit_plane_mesh(name: str) -> bpy.types.Mesh:
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
    return mesh


WATER_HALF_WIDTH_M = 20.0
WATER_FAR_M = 40.0


def _water_near_z(rig: StereoRig, half_sizes) -> float:
    """Rig-frame depth just beyond every point of both outer port surfaces (m)."""
    near = 0.0
    left_from_right = _homogeneous(rig.R.T, -rig.R.T @ rig.T)
    for cam, pose, halves in zip((rig.left, rig.right), (np.eye(4), left_from_right), half_sizes):
        if cam.port is None:
            near = max(near, pose[2, 3])
            continue
        corners = np.array([[sx, sy, 0.0, 1.0] for sx in (-1, 1) for sy in (-1, 1)])
        M = pose @ _port_plane_matrix(cam.port.normal, cam.port.outer_distance_m, halves[1])
        near = max(near, float((corners @ M.T)[:, 2].max()))
    return near + 0.002


def _box_mesh(name: str, near_z: float) -> bpy.types.Mesh:
    """The water region: a box in the rig frame from ``near_z`` to WATER_FAR_M, faces outwards."""
    h, z0, z1 = WATER_HALF_WIDTH_M, near_z, WATER_FAR_M
    verts = [(x, y, z) for z in (z0, z1) for y in (-h, h) for x in (-h, h)]
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    return mesh


def existing_rig_objects() -> list[str]:
    """Names of objects or the collection that :func:`build_rig` would create, already in the file."""
    names = [ROOT, *[f"UW {s} {part}" for s in SIDES for part in ("Frame", "Camera", "Port Inner", "Port Outer")],
             "UW Water"]
    found = [n for n in names if n in bpy.data.objects]
    if COLLECTION in bpy.data.collections:
        found.insert(0, f"collection '{COLLECTION}'")
    return found


def remove_rig() -> None:
    """Delete the rig collection and everything in it (objects and their data)."""
    coll = bpy.data.collections.get(COLLECTION)
    if coll is None:
        return
    owners = {bpy.types.Camera: bpy.data.cameras, bpy.types.Mesh: bpy.data.meshes}
    for obj in list(coll.all_objects):
        data = obj.data
        bpy.data.objects.remove(obj)
        if data is not None and data.users == 0 and type(data) in owners:
            owners[type(data)].remove(data)  # other data (a user's light, ...) is left to Blender's purge
    bpy.data.collections.remove(coll)


def build_rig(scene, rig: StereoRig, *, replace: bool = False) -> bpy.types.Object:
    """Create the virtual housing rig of ``rig`` in ``scene`` (see the module docstring); returns
    "UW Rig". Refuses (RigBuildError, nothing created) if skew is present or a rig exists and
    ``replace`` is False."""
    check_representable(rig)
    existing = existing_rig_objects()
    if existing and not replace:
        raise RigBuildError(f"the file already has {', '.join(existing[:3])}; remove it or build with "
                            f"'Replace Existing'")
    half_sizes = [port_half_sizes(cam) if cam.port is not None else None for cam in (rig.left, rig.right)]
    if replace:
        coll = bpy.data.collections.get(COLLECTION)
        ours = {o.name for o in coll.all_objects} if coll is not None else set()
        strangers = [n for n in existing_rig_objects() if n in bpy.data.objects and n not in ours]
        if strangers:  # checked before anything is deleted
            raise RigBuildError(f"object '{strangers[0]}' is not in the '{COLLECTION}' collection; "
                                f"rename it first")
        remove_rig()

    coll = bpy.data.collections.new(COLLECTION)
    scene.collection.children.link(coll)

    def new_object(name, data, parent, local):
        obj = bpy.data.objects.new(name, data)
        coll.objects.link(obj)
        obj.parent = parent
        obj.matrix_parent_inverse = Matrix.Identity(4)
        obj.matrix_basis = _matrix(local)
        return obj

    root = new_object(ROOT, None, None, np.eye(4))
    root.empty_display_type = 'ARROWS'
    root.empty_display_size = 0.1
    root[RIG_PROPERTY] = json.dumps(rig.to_dict())
    left_from_right = _homogeneous(rig.R.T, -rig.R.T @ rig.T)
    for side, cam, pose, halves in zip(SIDES, (rig.left, rig.right), (np.eye(4), left_from_right), half_sizes):
        frame = new_object(f"UW {side} Frame", None, root, pose)
        frame.empty_display_type = 'PLAIN_AXES'
        frame.empty_display_size = 0.03
        cam_data = bpy.data.cameras.new(f"UW {side} Camera")
        settings = blender_intrinsics(cam.pinhole)
        cam_data.sensor_fit = 'HORIZONTAL'
        cam_data.sensor_width = settings["sensor_width"]
        cam_data.lens = settings["lens"]
        cam_data.shift_x, cam_data.shift_y = settings["shift_x"], settings["shift_y"]
        # well below the inner glass (TOOLCHAIN: a clip_start beyond it hides the first surface)
        cam_data.clip_start = min(0.001, cam.port.interface_distance_m / 4) if cam.port is not None else 0.001
        cam_data.clip_end = 1000.0
        cam_data.display_size = 0.05
        cam_obj = new_object(f"UW {side} Camera", cam_data, frame, _homogeneous(CV_FROM_BLENDER_CAM, np.zeros(3)))
        cam_obj["uw_image_size"] = list(cam.image_size)
        cam_obj["uw_pixel_aspect"] = list(settings["pixel_aspect"])
        cam_obj["uw_distortion"] = cam.pinhole.dist.tolist()
        if cam.port is None:
            continue
        p = cam.port
        for part, dist, half, ior in (("Inner", p.interface_distance_m, halves[0], p.n_glass / p.n_air),
                                      ("Outer", p.outer_distance_m, halves[1], p.n_water / p.n_glass)):
            obj = new_object(f"UW {side} Port {part}", _unit_plane_mesh(f"UW {side} Port {part}"), frame,
                             _port_plane_matrix(p.normal, dist, half))
            obj.data.materials.append(_refraction_material(f"UW {side} Port {part}", ior))
            obj["uw_index_m"] = [p.n_air, p.n_glass, p.n_water]
    water = new_object("UW Water", _box_mesh("UW Water", _water_near_z(rig, half_sizes)), root, np.eye(4))
    water.display_type = 'WIRE'
    water.hide_render = True  # a medium is switched on by water.set_water_medium
    scene.camera = bpy.data.objects["UW Left Camera"]
    apply_render_settings(scene, blender_intrinsics(rig.left.pinhole))
    return root


def apply_render_settings(scene, settings: dict) -> None:
    """Scene resolution and pixel aspect for one camera (see :func:`blender_intrinsics`)."""
    r = scene.render
    r.resolution_x, r.resolution_y = settings["resolution"]
    r.resolution_percentage = 100
    r.pixel_aspect_x, r.pixel_aspect_y = settings["pixel_aspect"]


# ---------------------------------------------------------------------- read back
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
                            f"port cannot be modelled (rotate 'UW {side} Frame' to tilt the whole port)")
    n_air, n_glass, n_water = inner["uw_index_m"]
    ior_in, ior_out = _refraction_ior(inner), _refraction_ior(outer)
    if not _close(ior_in, n_glass / n_air, 2.0) or not _close(ior_out, n_water / n_glass, 2.0):
        n_glass = ior_in * n_air  # the user changed the materials: they are what renders
        n_water = ior_out * n_glass
    d_in, d_out = float(local_inner[:3, 3] @ n), float(local_outer[:3, 3] @ n)
    return FlatPort(normal=n / np.linalg.norm(n), interface_distance_m=d_in, glass_thickness_m=d_out - d_in,
                    n_air=n_air, n_glass=n_glass, n_water=n_water)


def read_rig_from_blender_data(root) -> tuple[StereoRig, list[str]]:
    """The StereoRig rebuilt from Blender's own (float32) data: camera settings, object transforms
    and glass IORs. Edits that no StereoRig can describe raise RigBuildError."""
    objects = bpy.data.objects
    cams, frames = [], []
    for side in SIDES:
        frame = objects.get(f"UW {side} Frame")
        cam_obj = objects.get(f"UW {side} Camera")
        if frame is None or cam_obj is None or frame.parent != root or cam_obj.parent != frame:
            raise RigBuildError(f"the rig under '{root.name}' is incomplete: 'UW {side} Frame' with its camera "
                                f"'UW {side} Camera' is missing or re-parented; build the rig again")
        if not all(key in cam_obj for key in ("uw_image_size", "uw_pixel_aspect", "uw_distortion")):
            raise RigBuildError(f"'{cam_obj.name}' lost its uw_* properties; build the rig again")
        local = _local(cam_obj)
        if not _close(local[:3, :3], CV_FROM_BLENDER_CAM) or not _close(local[:3, 3], 0.0):
            raise RigBuildError(f"'{cam_obj.name}' was moved inside its frame, which would move it away from its "
                                f"port; move or rotate 'UW {side} Frame' instead")
        pinhole = pinhole_from_blender(cam_obj.data, tuple(cam_obj["uw_image_size"]),
                                       tuple(cam_obj["uw_pixel_aspect"]), list(cam_obj["uw_distortion"]))
        inner, outer = objects.get(f"UW {side} Port Inner"), objects.get(f"UW {side} Port Outer")
        port = None
        if inner is not None and outer is not None:
            port = _read_port(side, _local(inner), _local(outer), inner, outer)
        cams.append(RefractiveCamera(pinhole=pinhole, port=port))
        frames.append(_local(frame))
    left_from_right = np.linalg.inv(frames[0]) @ frames[1]
    R = _nearest_rotation(left_from_right[:3, :3]).T
    T = -R @ left_from_right[:3, 3]
    stored = _stored_rig(root)
    return StereoRig(left=cams[0], right=cams[1], R=R, T=T, metadata=stored.metadata if stored else {}), []


def _nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation closest to M (float32 matrices are orthonormal to ~1e-7 only)."""
    U, _, Vt = np.linalg.svd(M)
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def _differences(a, b, path="") -> list[str]:
    """Fields of two rig dicts that differ by more than float32 precision (relative FLOAT32_TOLERANCE)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{path}.{k}".lstrip("."))]
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if x.shape == y.shape and np.all(np.abs(x - y) <= FLOAT32_TOLERANCE * np.maximum(1.0, np.abs(x))):
            return []
        return [f"{path}: stored {a}, scene {b}"]
    if isinstance(a, float) or isinstance(b, float):
        if a is not None and b is not None and abs(a - b) <= FLOAT32_TOLERANCE * max(1.0, abs(a)):
            return []
    elif a == b:
        return []
    return [f"{path}: stored {a}, scene {b}"]
