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


#: the sigma colour ramp: (sigma mm, linear RGB) stops, blue (sharp) through green and yellow to red
#: (1 mm and worse); points with no sigma (not refined) are grey
SIGMA_RAMP = ((0.0, (0.05, 0.1, 0.8)), (0.15, (0.05, 0.6, 0.2)), (0.4, (0.9, 0.8, 0.05)), (1.0, (0.8, 0.05, 0.05)))
NO_SIGMA_RGB = (0.3, 0.3, 0.3)


def add_sigma(mesh: bpy.types.Mesh, sigma_m) -> None:
    """Each vertex's sigma (m, NaN: none) on ``mesh`` as the float attribute "sigma_mm" and, through
    SIGMA_RAMP, the colour attribute "sigma_colour" (the active one: Viewport Shading > Solid >
    Attribute shows it)."""
    sigma_mm = np.asarray(sigma_m, float) * 1e3
    mesh.attributes.new("sigma_mm", 'FLOAT', 'POINT').data.foreach_set("value", sigma_mm.astype(np.float32))
    stops = np.array([s for s, _ in SIGMA_RAMP])
    rgb = np.stack([np.interp(sigma_mm, stops, [c[k] for _, c in SIGMA_RAMP]) for k in range(3)], -1)
    rgb[~np.isfinite(sigma_mm)] = NO_SIGMA_RGB
    colours = mesh.color_attributes.new("sigma_colour", 'FLOAT_COLOR', 'POINT')
    colours.data.foreach_set("color", np.column_stack([rgb, np.ones(len(rgb))]).astype(np.float32).ravel())
    mesh.color_attributes.active_color = colours
