"""Bridge: the optional water medium of the virtual rig (absorption, scattering, marine snow), for
realistic test images. Off by default: geometry tests need clear water."""

from __future__ import annotations

import bpy
import numpy as np

from .errors import RigBuildError
from .names import MARINE_SNOW, RIG_ROOT, WATER, WATER_MEDIUM
from .node_trees import node_tree


def _medium_material(absorption_per_m, scattering_per_m: float, anisotropy: float) -> bpy.types.Material:
    """Volume absorption (RGB coefficients, 1/m) plus Henyey-Greenstein scattering (1/m).
    Cycles' absorption coefficient is density * (1 - colour), so density = max(a), colour = 1 - a / max(a)."""
    mat = bpy.data.materials.get(WATER_MEDIUM) or bpy.data.materials.new(WATER_MEDIUM)
    tree = node_tree(mat)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    a = np.asarray(absorption_per_m, dtype=float)
    density = float(a.max()) if a.max() > 0 else 0.0
    absorb = nodes.new("ShaderNodeVolumeAbsorption")
    absorb.inputs["Density"].default_value = density
    absorb.inputs["Color"].default_value = (*(1.0 - a / density if density > 0 else np.ones(3)), 1.0)
    scatter = nodes.new("ShaderNodeVolumeScatter")
    scatter.inputs["Density"].default_value = scattering_per_m
    scatter.inputs["Anisotropy"].default_value = anisotropy
    add = nodes.new("ShaderNodeAddShader")
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(absorb.outputs[0], add.inputs[0])
    links.new(scatter.outputs[0], add.inputs[1])
    links.new(add.outputs[0], out.inputs["Volume"])
    mat["uw_absorption_per_m"] = a.tolist()
    mat["uw_scattering_per_m"] = float(scattering_per_m)
    return mat


def _snow_mesh(count: int, near_z: float, seed: int) -> bpy.types.Mesh:
    """``count`` small octahedra (1-3 mm) scattered in the rig frame, 0.3-6 m beyond the ports."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform([-2.0, -1.5, near_z + 0.3], [2.0, 1.5, near_z + 6.0], (count, 3))
    sizes = rng.uniform(0.0005, 0.0015, count)
    unit = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    tris = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    verts = (centres[:, None, :] + sizes[:, None, None] * unit[None]).reshape(-1, 3)
    faces = (tris[None] + 6 * np.arange(count)[:, None, None]).reshape(-1, 3)
    mesh = bpy.data.meshes.new(MARINE_SNOW)
    mesh.from_pydata(verts, [], faces)
    return mesh


def set_water_medium(scene, *, enabled: bool, absorption_per_m=(0.45, 0.07, 0.04), scattering_per_m: float = 0.1,
                     anisotropy: float = 0.9, particles: int = 0, seed: int = 0) -> None:
    """Switch the medium of "UW Water" on or off; (re)create ``particles`` specks of marine snow."""
    water = bpy.data.objects.get(WATER)
    root = bpy.data.objects.get(RIG_ROOT)
    if water is None or root is None:
        raise RigBuildError("no virtual rig in this file: build the rig first")
    if min(absorption_per_m) < 0 or scattering_per_m < 0 or not -1 < anisotropy < 1 or particles < 0:
        raise RigBuildError("water medium: coefficients must be >= 0 (1/m), anisotropy in (-1, 1), particles >= 0")
    water.data.materials.clear()
    if enabled:
        water.data.materials.append(_medium_material(absorption_per_m, scattering_per_m, anisotropy))
    water.hide_render = not enabled
    old = bpy.data.objects.get(MARINE_SNOW)
    if old is not None:
        mesh = old.data
        bpy.data.objects.remove(old)
        bpy.data.meshes.remove(mesh)
    if enabled and particles > 0:
        near_z = min(v.co.z for v in water.data.vertices)
        snow = bpy.data.objects.new(MARINE_SNOW, _snow_mesh(particles, near_z, seed))
        for coll in water.users_collection:
            coll.objects.link(snow)
        snow.parent = root
        mat = bpy.data.materials.get(MARINE_SNOW) or bpy.data.materials.new(MARINE_SNOW)
        tree = node_tree(mat)
        tree.nodes.clear()
        emit = tree.nodes.new("ShaderNodeEmission")
        emit.inputs["Strength"].default_value = 0.5
        tree.links.new(emit.outputs[0], tree.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
        snow.data.materials.append(mat)
