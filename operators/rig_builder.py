"""Bridge: a StereoRig <-> a virtual housing rig in the Blender scene (cameras, glass ports, water).

Layout of what :func:`build_rig` creates (all in the collection "UW Stereo Rig"):

- "UW Rig": an empty whose local frame IS the rig frame (the left camera's OpenCV frame: x right,
  y down, z forward), placed in Blender's Z-up world by :func:`world_from_rig` (the rig looks along
  +Y with Z up); move it to move everything;
- "UW Left Frame" / "UW Right Frame": empties in that camera's OpenCV frame (children of "UW Rig");
- "UW Left Camera" / "UW Right Camera": Blender cameras (children of their frame; Blender cameras
  look down -z with +y up, hence the local rotation diag(1, -1, -1));
- "UW Left Port Inner/Outer", ...: the two glass surfaces of each port (children of the frame). A
  flat port's are planes whose normals face the camera, with pure Refraction BSDFs of relative IOR
  n_glass / n_air (inner) and n_water / n_glass (outer): Cycles has no nested dielectrics. A dome's
  are spherical caps (objects at the dome centre, vertices exactly on the sphere every
  :data:`DOME_STEP_RAD`, normals outwards) whose material uses the EXACT sphere normal at each hit
  (minus the object position, normalised: facing the rays), not the facets', with IOR n_air / n_glass
  (inner) and n_glass / n_water (outer): the rays hit both caps from inside, where Cycles uses
  1 / IOR (TOOLCHAIN.md). A
  shared flat interface is built as each camera's own pair of planes in the same world plane (the
  renderer shows each camera only its own port);
- "UW Water": the water region in front of the ports, a box (shown as a wire frame, rendered only
  when water.set_water_medium gives it absorption and scattering).

Blender stores transforms and camera settings in float32: the exact rig (doubles) is kept as JSON
in the custom property ``uw_stereo_rig`` of "UW Rig", and rig_reader.read_rig reads it back. The
camera settings come from blender_camera; every name from names.
"""

from __future__ import annotations

import json

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon import RefractiveCamera, StereoRig
from ..uw_stereo_addon.geometry.dome import sphere_exit
from ..uw_stereo_addon.geometry.world import world_from_rig  # the one rig -> Z-up world transform
from .blender_camera import CV_FROM_BLENDER_CAM, apply_render_settings, blender_intrinsics, check_representable
from .errors import RigBuildError
from .names import LEFT_CAMERA, RIG_COLLECTION, RIG_ROOT, SIDES, WATER, camera, frame, port
from .node_trees import node_tree

RIG_PROPERTY = "uw_stereo_rig"


# ---------------------------------------------------------------------- objects
def _matrix(a: np.ndarray) -> Matrix:
    return Matrix([list(map(float, row)) for row in a])


def _homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return M


def _port_plane_matrix(normal: np.ndarray, distance: float, half_size: float) -> np.ndarray:
    """Local matrix (camera OpenCV frame) of a port surface (:data:`PORT_TRIANGLE`): its unit square
    centred on the axis point distance * n, its +z (the mesh normal) facing the camera (-n), scaled
    to 2 * half_size across."""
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
    border = cam.pinhole.border_pixels()
    n = cam.port.normal
    air = cam.pinhole.backproject(border)
    inner = air * (cam.port.interface_distance_m / (air @ n))[:, None]
    outer = cam.backproject(border).origins

    def half(points):
        radial = points - (points @ n)[:, None] * n  # in the plane: a square of this half-width covers it
        return float(np.linalg.norm(radial, axis=1).max()) * margin + 0.005

    return half(inner), half(outer)


def _refraction_material(name: str, ior: float, *, sphere_normal: bool = False) -> bpy.types.Material:
    """A pure refraction material of relative index ``ior``; with ``sphere_normal`` its shading normal
    is the exact normal of a sphere centred on the object's origin (minus the object position,
    normalised, turned into world space: it must face the rays, which come from inside; the outward
    normal renders black), so a faceted cap refracts as the true sphere."""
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
    if sphere_normal:
        coords = nodes.new("ShaderNodeTexCoord")
        to_world = nodes.new("ShaderNodeVectorTransform")
        to_world.vector_type, to_world.convert_from, to_world.convert_to = 'NORMAL', 'OBJECT', 'WORLD'
        unit = nodes.new("ShaderNodeVectorMath")
        unit.operation = 'NORMALIZE'
        inward = nodes.new("ShaderNodeVectorMath")
        inward.operation = 'SCALE'
        inward.inputs["Scale"].default_value = -1.0
        links.new(coords.outputs["Object"], to_world.inputs["Vector"])
        links.new(to_world.outputs["Vector"], unit.inputs[0])
        links.new(unit.outputs["Vector"], inward.inputs[0])
        links.new(inward.outputs["Vector"], bsdf.inputs["Normal"])
    return mat


#: Angular spacing of a dome cap's vertices near its axis (rad): the facets only carry the hits, the
#: material gives the exact normal, so the remaining error is the hit position's (TOOLCHAIN: a 2.5 mrad
#: grid leaves <= 2.2e-5 px).
DOME_STEP_RAD = 0.0025


def dome_cap_half_tan(cam: RefractiveCamera, margin: float = 1.15) -> tuple[float, float]:
    """For the inner and outer sphere of a dome camera: the half-width, as a tangent seen from the
    dome centre along the camera's z, of a square cap covering the whole field of view (rays of the
    image border) with a margin."""
    port = cam.port
    border = cam.pinhole.border_pixels()
    air = cam.pinhole.backproject(border)
    c = port.centre_m
    inner = sphere_exit(air, c, port.inner_radius_m)
    outer = cam.backproject(border).origins

    def half(points):
        d = points - c
        if np.any(d[:, 2] <= 0.2 * np.linalg.norm(d, axis=1)):
            raise RigBuildError("the dome camera sees more than a cap of +-78 deg around its axis; such a wide "
                                "field of view through a dome is not built")
        return float(np.abs(d[:, :2] / d[:, 2:]).max()) * margin

    return half(inner), half(outer)


def _dome_cap_mesh(name: str, radius: float, half_tan: float) -> bpy.types.Mesh:
    """A square spherical cap of ``radius`` m around +z (object frame at the sphere centre): the
    directions (a, b, 1) on a grid of tangents |a|, |b| <= ``half_tan`` every :data:`DOME_STEP_RAD`,
    normalised onto the sphere; triangles wound so their normals point outwards."""
    n = int(np.ceil(2 * half_tan / DOME_STEP_RAD)) + 1
    t = np.linspace(-half_tan, half_tan, n)
    a, b = np.meshgrid(t, t, indexing="ij")
    d = np.stack([a, b, np.ones_like(a)], axis=-1).reshape(-1, 3)
    verts = radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    k = (i * n + j).ravel()
    # (a, b) -> (a + da, b) -> (a + da, b + db): x cross y = +z, outwards
    tris = np.concatenate([np.stack([k, k + n, k + n + 1], -1), np.stack([k, k + n + 1, k + 1], -1)])
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], tris)
    mesh.validate()
    return mesh


#: A flat port surface in its local frame: ONE triangle around the unit square |x|, |y| <= 1. A
#: square of two triangles let through the rays that hit their shared diagonal exactly (Cycles'
#: intersection is not watertight there: single pixels seen without refraction, up to 120 px off,
#: found by the per-pixel oracle); one triangle has no inner edge.
PORT_TRIANGLE = ((-1.0, -1.0, 0.0), (3.0, -1.0, 0.0), (-1.0, 3.0, 0.0))


def _port_plane_mesh(name: str) -> bpy.types.Mesh:
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(PORT_TRIANGLE, [], [(0, 1, 2)])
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
        if cam.port.kind == "dome":  # the outer sphere's farthest point along the rig's z
            centre = pose @ np.append(cam.port.centre_m, 1.0)
            near = max(near, float(centre[2]) + cam.port.outer_radius_m)
            continue
        corners = np.column_stack([PORT_TRIANGLE, np.ones(3)])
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
    ours = [RIG_ROOT, *[name for s in SIDES for name in (frame(s), camera(s), port(s, "Inner"), port(s, "Outer"))],
            WATER]
    found = [n for n in ours if n in bpy.data.objects]
    if RIG_COLLECTION in bpy.data.collections:
        found.insert(0, f"collection '{RIG_COLLECTION}'")
    return found


def remove_rig() -> None:
    """Delete the rig collection and everything in it (objects and their data)."""
    coll = bpy.data.collections.get(RIG_COLLECTION)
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
    half_sizes = [None if cam.port is None else dome_cap_half_tan(cam) if cam.port.kind == "dome" else
                  port_half_sizes(cam) for cam in (rig.left, rig.right)]
    if replace:
        coll = bpy.data.collections.get(RIG_COLLECTION)
        ours = {o.name for o in coll.all_objects} if coll is not None else set()
        strangers = [n for n in existing_rig_objects() if n in bpy.data.objects and n not in ours]
        if strangers:  # checked before anything is deleted
            raise RigBuildError(f"object '{strangers[0]}' is not in the '{RIG_COLLECTION}' collection; "
                                f"rename it first")
        remove_rig()

    coll = bpy.data.collections.new(RIG_COLLECTION)
    scene.collection.children.link(coll)

    def new_object(name, data, parent, local):
        obj = bpy.data.objects.new(name, data)
        coll.objects.link(obj)
        obj.parent = parent
        obj.matrix_parent_inverse = Matrix.Identity(4)
        obj.matrix_basis = _matrix(local)
        return obj

    scene.unit_settings.system = 'METRIC'  # 1 Blender unit = 1 m (docs/conventions.md)
    scene.unit_settings.scale_length = 1.0
    root = new_object(RIG_ROOT, None, None, world_from_rig())
    root.empty_display_type = 'ARROWS'
    root.empty_display_size = 0.1
    root[RIG_PROPERTY] = json.dumps(rig.to_dict())
    left_from_right = _homogeneous(rig.R.T, -rig.R.T @ rig.T)
    for side, cam, pose, halves in zip(SIDES, (rig.left, rig.right), (np.eye(4), left_from_right), half_sizes):
        side_frame = new_object(frame(side), None, root, pose)
        side_frame.empty_display_type = 'PLAIN_AXES'
        side_frame.empty_display_size = 0.03
        cam_data = bpy.data.cameras.new(camera(side))
        settings = blender_intrinsics(cam.pinhole)
        cam_data.sensor_fit = 'HORIZONTAL'
        cam_data.sensor_width = settings["sensor_width"]
        cam_data.lens = settings["lens"]
        cam_data.shift_x, cam_data.shift_y = settings["shift_x"], settings["shift_y"]
        # well below the inner glass (TOOLCHAIN: a clip_start beyond it hides the first surface)
        cam_data.clip_start = 0.001 if cam.port is None else min(0.001, cam.port.clearance_m / 4)
        cam_data.clip_end = 1000.0
        cam_data.display_size = 0.05
        cam_obj = new_object(camera(side), cam_data, side_frame, _homogeneous(CV_FROM_BLENDER_CAM, np.zeros(3)))
        cam_obj["uw_image_size"] = list(cam.image_size)
        cam_obj["uw_pixel_aspect"] = list(settings["pixel_aspect"])
        cam_obj["uw_distortion"] = cam.pinhole.dist.tolist()
        if cam.port is None:
            continue
        p = cam.port
        if p.kind == "dome":
            at_centre = _homogeneous(np.eye(3), p.centre_m)
            for part, radius, half, ior in (("Inner", p.inner_radius_m, halves[0], p.n_air / p.n_glass),
                                            ("Outer", p.outer_radius_m, halves[1], p.n_glass / p.n_water)):
                obj = new_object(port(side, part), _dome_cap_mesh(port(side, part), radius, half), side_frame,
                                 at_centre)
                obj.data.materials.append(_refraction_material(port(side, part), ior, sphere_normal=True))
                obj["uw_index_m"] = [p.n_air, p.n_glass, p.n_water]
                obj["uw_dome_radius_m"] = radius
            continue
        for part, dist, half, ior in (("Inner", p.interface_distance_m, halves[0], p.n_glass / p.n_air),
                                      ("Outer", p.outer_distance_m, halves[1], p.n_water / p.n_glass)):
            obj = new_object(port(side, part), _port_plane_mesh(port(side, part)), side_frame,
                             _port_plane_matrix(p.normal, dist, half))
            obj.data.materials.append(_refraction_material(port(side, part), ior))
            obj["uw_index_m"] = [p.n_air, p.n_glass, p.n_water]
    water = new_object(WATER, _box_mesh(WATER, _water_near_z(rig, half_sizes)), root, np.eye(4))
    water.display_type = 'WIRE'
    water.hide_render = True  # a medium is switched on by water.set_water_medium
    scene.camera = bpy.data.objects[LEFT_CAMERA]
    apply_render_settings(scene, blender_intrinsics(rig.left.pinhole))
    return root
