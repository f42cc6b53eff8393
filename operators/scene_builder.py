"""Bridge: synthetic targets in the Blender scene (collection "UW Stereo Targets").

A target is exact geometry (see uw_stereo_addon.targets): its feature points are defined by the
mesh itself, so the ground truth needs no assumptions about texture sampling. Emissive targets
(default) need no lights; lit targets get diffuse materials and a sun.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon.geometry.poses import Pose
from ..uw_stereo_addon.imaging.target_mesh import BLACK, GREY, TEXTURED, WHITE
from .errors import RigBuildError
from .names import LEFT_FRAME, RIG_ROOT, SUN, TARGET, TARGETS_COLLECTION
from .node_trees import node_tree


def _material(name: str, kind: int, emissive: bool) -> bpy.types.Material:
    """One of the target materials (uw_stereo_addon.targets WHITE, BLACK, GREY, TEXTURED)."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    tree = node_tree(mat)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    if emissive:
        shader = nodes.new("ShaderNodeEmission")
        colour, strength = shader.inputs["Color"], shader.inputs["Strength"]
        strength.default_value = 1.0
    else:
        shader = nodes.new("ShaderNodeBsdfDiffuse")
        colour = shader.inputs["Color"]
    links.new(shader.outputs[0], out.inputs["Surface"])
    if kind == TEXTURED:
        # non-repeating, high-contrast texture fixed to the object (moves with it, same in both views)
        coords = nodes.new("ShaderNodeTexCoord")
        noise = nodes.new("ShaderNodeTexNoise")
        noise.inputs["Scale"].default_value = 40.0
        noise.inputs["Detail"].default_value = 6.0
        ramp = nodes.new("ShaderNodeValToRGB")
        ramp.color_ramp.elements[0].position, ramp.color_ramp.elements[1].position = 0.35, 0.65
        links.new(coords.outputs["Object"], noise.inputs["Vector"])
        links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
        links.new(ramp.outputs["Color"], colour)
    else:
        value = {WHITE: 1.0, BLACK: 0.0, GREY: 0.35}[kind]
        if not emissive:
            value = max(value * 0.9, 0.03)  # paper-like albedos
        colour.default_value = (value, value, value, 1.0)
    return mat


def _collection(scene) -> bpy.types.Collection:
    coll = bpy.data.collections.get(TARGETS_COLLECTION)
    if coll is None:
        coll = bpy.data.collections.new(TARGETS_COLLECTION)
        scene.collection.children.link(coll)
    return coll


def build_target(scene, target, *, emissive: bool = True, replace: bool = False) -> bpy.types.Object:
    """The target (any of uw_stereo_addon.targets) as the mesh object "UW Target"."""
    if TARGET in bpy.data.objects:
        if not replace:
            raise RigBuildError(f"the file already has an object '{TARGET}'; build with 'Replace Existing'")
        old = bpy.data.objects[TARGET]
        mesh = old.data
        bpy.data.objects.remove(old)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)
    geometry = target.mesh()
    mesh = bpy.data.meshes.new(TARGET)
    mesh.from_pydata(geometry.vertices, [], [list(f) for f in geometry.faces])
    for kind, name in ((WHITE, "White"), (BLACK, "Black"), (GREY, "Grey"), (TEXTURED, "Textured")):
        mesh.materials.append(_material(f"{TARGET} {name}{'' if emissive else ' Lit'}", kind, emissive))
    mesh.polygons.foreach_set("material_index", geometry.materials.astype(np.int32))
    mesh.update()
    obj = bpy.data.objects.new(TARGET, mesh)
    _collection(scene).objects.link(obj)
    obj["uw_target"] = target.spec
    if not emissive and SUN not in bpy.data.objects:
        # light from behind the cameras (along the rig's +z, 20 deg oblique), moving with the rig
        sun = bpy.data.objects.new(SUN, bpy.data.lights.new(SUN, 'SUN'))
        sun.data.energy = 4.0
        _collection(scene).objects.link(sun)
        sun.parent = bpy.data.objects.get(RIG_ROOT)
        sun.rotation_euler = (np.pi + np.radians(20.0), np.radians(10.0), 0.0)
    return obj


def place_target(obj, pose: Pose) -> None:
    """Put the target at ``pose`` (left_from_target): relative to the left camera's frame "UW Left Frame"
    (the rig frame, wherever the user moved it)."""
    frame = bpy.data.objects.get(LEFT_FRAME)
    if frame is None:
        raise RigBuildError(f"no '{LEFT_FRAME}' in this file: build the rig first")
    obj.matrix_world = frame.matrix_world @ Matrix([list(map(float, row)) for row in pose.matrix()])
