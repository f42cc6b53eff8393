"""Meshes from numpy arrays, in bulk (foreach_set: from_pydata on a million vertices stalls the UI)."""

import bpy
import numpy as np


def new_mesh(name: str, vertices, faces) -> bpy.types.Mesh:
    """A new mesh ``name`` with ``vertices`` (V, 3) and ``faces`` (F, k) of k vertex indices each
    (k = 3 triangles, 4 quads; F may be 0), its edges computed."""
    faces = np.asarray(faces, np.int32).reshape(len(faces), -1) if len(faces) else np.zeros((0, 3), np.int32)
    k = faces.shape[1]
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.asarray(vertices, np.float32).ravel())
    if len(faces):
        mesh.loops.add(k * len(faces))
        mesh.loops.foreach_set("vertex_index", faces.ravel())
        mesh.polygons.add(len(faces))
        mesh.polygons.foreach_set("loop_start", np.arange(0, k * len(faces), k, dtype=np.int32))
        mesh.polygons.foreach_set("loop_total", np.full(len(faces), k, np.int32))
    mesh.update(calc_edges=True)
    return mesh
