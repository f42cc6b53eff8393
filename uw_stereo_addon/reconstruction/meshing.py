"""Watertight meshes of dense surfaces: screened Poisson reconstruction (pycolmap's, on the CPU) of a
dense surface's points with its mesh's normals. It fills the holes where the surface continues
(no texture, a glint) and joins the grid's patches into one surface; low-density parts (where
Poisson would invent surface far from any point) are trimmed. :func:`poisson` does the same for
any oriented points (a survey's pairs fused into one surface: survey.model).

Frames and units: metres, the LEFT camera frame (OpenCV), as the dense surface (:func:`poisson`:
the points' own frame).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from .dense import DenseSurface
from .refinement import NORMAL_RINGS, vertex_normals

#: the vertex properties pycolmap's Poisson writes (with "value", the density, when it trims); its
#: faces are "list int int vertex_indices"
POISSON_VERTEX = {"float": "<f4", "uchar": "u1"}


def _write_oriented_points(path: Path, points: np.ndarray, normals: np.ndarray, grey: np.ndarray) -> None:
    """COLMAP's fused-points PLY: x y z nx ny nz (float) red green blue (uchar)."""
    names = ["x", "y", "z", "nx", "ny", "nz"]
    dtype = [(k, "<f4") for k in names] + [(k, "u1") for k in ("red", "green", "blue")]
    vertex = np.zeros(len(points), dtype)
    for k, column in zip(names, np.column_stack([points, normals]).T):
        vertex[k] = column
    for k in ("red", "green", "blue"):
        vertex[k] = grey
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
              + "".join(f"property {'float' if t == '<f4' else 'uchar'} {k}\n" for k, t in dtype) + "end_header\n")
    path.write_bytes(header.encode("ascii") + vertex.tobytes())


def _read_poisson(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (N, 3), faces (F, 3), grey (N,)) of pycolmap's Poisson output."""
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    header = data[:max(end, 0)].decode("ascii", "replace").splitlines()
    counts = {line.split()[1]: int(line.split()[2]) for line in header if line.startswith("element ")}
    if end < 0 or set(counts) != {"vertex", "face"}:
        raise UWStereoError(f"pycolmap's Poisson mesh is not a PLY of vertices and faces: {header}")
    properties = [line.split()[1:] for line in header if line.startswith("property")]
    names = [p[-1] for p in properties[:-1]]
    if (properties[-1] != ["list", "int", "int", "vertex_indices"] or names[:3] != ["x", "y", "z"]
            or "red" not in names or any(p[0] not in POISSON_VERTEX for p in properties[:-1])):
        raise UWStereoError(f"pycolmap's Poisson mesh has an unexpected layout: {header}")
    body = data[end + len(b"end_header\n"):]
    vertex = np.frombuffer(body, [(k, POISSON_VERTEX[t]) for t, k in properties[:-1]], count=counts["vertex"])
    face = np.frombuffer(body, [("n", "<i4"), ("v", "<i4", 3)], count=counts["face"], offset=vertex.nbytes)
    if np.any(face["n"] != 3):
        raise UWStereoError("pycolmap's Poisson mesh has faces that are not triangles")
    points = np.column_stack([vertex["x"], vertex["y"], vertex["z"]]).astype(float)
    return points, face["v"].astype(np.int64), vertex["red"].copy()


def watertight(surface: DenseSurface, *, depth: int = 9, trim: float = 5.0) -> tuple:
    """A watertight-where-supported mesh of ``surface``: (points (N, 3) m, faces (F, 3), grey (N,)).

    ``depth``: the Poisson octree's depth (9: cells of 1/512 of the surface's extent; 10 gives the
    same accuracy on the renders, in 1.5x the time);
    ``trim``: drop the parts whose point density is below this level (pycolmap's trim; 0 keeps the
    closed surface Poisson makes around everything; 7 and more also drop the filling of a 40 mm hole
    in a sample surface at 0.85 m, which 5 keeps, within 0.8 mm of the true plate)."""
    normals = vertex_normals(surface.points, surface.faces, rings=NORMAL_RINGS)
    keep = np.all(np.isfinite(normals), axis=1)  # points in no triangle have no normal
    return poisson(surface.points[keep], normals[keep], surface.grey[keep], depth=depth, trim=trim)


def poisson(points: np.ndarray, normals: np.ndarray, grey: np.ndarray, *, depth: int, trim: float) -> tuple:
    """pycolmap's screened Poisson surface of oriented ``points`` (N, 3) m with unit ``normals``
    (N, 3) (towards the cameras) and ``grey`` (N,) uint8: (points (V, 3) m, faces (F, 3), grey (V,)),
    in the points' frame; ``depth`` and ``trim`` as for :func:`watertight`."""
    import pycolmap

    if len(points) < 100:
        raise UWStereoError(f"a watertight mesh needs at least 100 surface points in triangles, got {len(points)}")
    options = pycolmap.PoissonMeshingOptions()
    options.depth, options.trim = int(depth), float(trim)
    with tempfile.TemporaryDirectory(prefix="uw_stereo_poisson_") as tmp:
        source, mesh = Path(tmp) / "points.ply", Path(tmp) / "mesh.ply"
        _write_oriented_points(source, points, normals, grey)
        try:
            pycolmap.poisson_meshing(str(source), str(mesh), options)
        except (RuntimeError, ValueError) as e:
            raise UWStereoError(f"pycolmap's Poisson meshing failed: {e}") from None
        if not mesh.is_file():
            raise UWStereoError("pycolmap's Poisson meshing wrote no mesh")
        points, faces, grey = _read_poisson(mesh)
    if len(faces) == 0:
        raise UWStereoError(f"the watertight mesh came out empty (trim {trim:g} removed everything): lower the trim")
    return points, faces, grey
