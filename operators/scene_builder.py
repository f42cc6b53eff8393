"""Bridge: synthetic targets in the Blender scene (collection "UW Stereo Targets").

A target is exact geometry (see uw_stereo_addon.targets): its feature points are mesh vertices, so
the ground truth needs no texture sampling assumptions. Emissive targets (default) need no lights;
lit targets get a diffuse material and a sun.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from ..uw_stereo_addon.synthetic import Pose
from ..uw_stereo_addon.targets import Chessboard
from .node_trees import node_tree
from .rig_builder import ROOT, RigBuildError

COLLECTION = "UW Stereo Targets"
TARGET = "UW Target"


def _material(name: str, colour: float, emissive: bool) -> bpy.types.Material:
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    tree = node_tree(mat)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    if emissive:
        shader = nodes.new("ShaderNodeEmission")
        shader.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        shader.inputs["Strength"].default_value = colour
        links.new(shader.outputs["Emission"], out.inputs["Surface"])
    else:
        shader = nodes.new("ShaderNodeBsdfDiffuse")
        shader.inputs["Color"].default_value = (colour, colour, colour, 1.0)
        links.new(shader.outputs["BSDF"], out.inputs["Surface"])
    return mat


def _collection(scene) -> bpy.types.Collection:
    coll = bpy.data.collections.get(COLLECTION)
    if coll is None:
        coll = bpy.data.collections.new(COLLECTION)
        scene.collection.children.link(coll)
    return coll


def build_chessboard(scene, board: Chessboard, *, emissive: bool = True, replace: bool = False) -> bpy.types.Object:
    """The board as a mesh object "UW Target" (white and black faces, two materials)."""
    if TARGET in bpy.data.objects:
        if not replace:
            raise RigBuildError(f"the file already has an object '{TARGET}'; build with 'Replace Existing'")
        old = bpy.data.objects[TARGET]
        mesh = old.data
        bpy.data.objects.remove(old)
        if mesh.users == 0:
            bpy.data.meshes.remove(mesh)
    vertices, quads, dark = board.mesh()
    mesh = bpy.data.meshes.new(TARGET)
    mesh.from_pydata(vertices, [], quads)
    mesh.materials.append(_material("UW Target White", 1.0, emissive))
    mesh.materials.append(_material("UW Target Black", 0.0 if emissive else 0.03, emissive))
    mesh.polygons.foreach_set("material_index", dark.astype(np.int32))
    mesh.update()
    obj = bpy.data.objects.new(TARGET, mesh)
    _collection(scene).objects.link(obj)
    obj["uw_target"] = board.spec
    if not emissive and "UW Sun" not in bpy.data.objects:
        sun = bpy.data.objects.new("UW Sun", bpy.data.lights.new("UW Sun", 'SUN'))
        sun.data.energy = 3.0
        _collection(scene).objects.link(sun)
    return obj


def place_target(obj, pose: Pose) -> None:
    """Put the target at ``pose`` (left_from_target) relative to the rig object "UW Rig"."""
    root = bpy.data.objects.get(ROOT)
    if root is None:
        raise RigBuildError("no 'UW Rig' in this file: build the rig first")
    obj.matrix_world = root.matrix_world @ Matrix([list(map(float, row)) for row in pose.matrix()])
