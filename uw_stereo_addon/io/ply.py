"""Binary PLY files of surfaces and point clouds (docs/file-formats.md): vertices in metres with a
grey value and, for refined surfaces, each vertex's sigma (m); triangles; written atomically, read
strictly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UWStereoError
from .files import atomic_output_path


class PlyError(UWStereoError, ValueError):
    """A file that is not a uw-stereo PLY, or is cut short."""


PLY_PROPERTIES = ["property float x", "property float y", "property float z", "property uchar red",
                  "property uchar green", "property uchar blue", "property list uchar int vertex_indices"]
#: the optional vertex property after the colour: the point's 1-sigma along the surface normal (m,
#: NaN where it has none)
SIGMA_PROPERTY = "property float sigma"
WITH_SIGMA = PLY_PROPERTIES[:6] + [SIGMA_PROPERTY, PLY_PROPERTIES[6]]


def _vertex_dtype(with_sigma: bool) -> list:
    return [("xyz", "<f4", 3), ("rgb", "u1", 3)] + ([("sigma", "<f4")] if with_sigma else [])


def write_ply(path, points: np.ndarray, grey: np.ndarray, faces: np.ndarray | None = None, *,
              sigma: np.ndarray | None = None, overwrite: bool = False, frame: str = "left camera frame") -> Path:
    """Binary little-endian PLY: vertices x, y, z (float32, m, in ``frame``, named in its header
    comment) with the grey value (N,) as red, green and blue and, when given, ``sigma`` (N,) m (NaN:
    none), and triangles (F, 3) (none: a point cloud); written atomically."""
    faces = np.zeros((0, 3), np.int64) if faces is None else faces
    n, f = len(points), len(faces)
    properties = PLY_PROPERTIES if sigma is None else WITH_SIGMA
    vertex_props, face_props = "\n".join(properties[:-1]), properties[-1]
    header = (f"ply\nformat binary_little_endian 1.0\ncomment uw-stereo surface, metres, {frame}\n"
              f"element vertex {n}\n{vertex_props}\nelement face {f}\n{face_props}\nend_header\n").encode("ascii")
    vertex = np.zeros(n, dtype=_vertex_dtype(sigma is not None))
    vertex["xyz"] = points
    vertex["rgb"] = np.repeat(np.asarray(grey)[:, None], 3, axis=1)
    if sigma is not None:
        vertex["sigma"] = sigma
    face = np.zeros(f, dtype=[("n", "u1"), ("v", "<i4", 3)])
    face["n"], face["v"] = 3, faces
    with atomic_output_path(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header)
            fh.write(vertex.tobytes())
            fh.write(face.tobytes())
    return Path(path)


@dataclass(frozen=True)
class PlySurface:
    """What a PLY of :func:`write_ply` holds: ``points`` (N, 3) m, ``faces`` (F, 3), ``grey`` (N,)
    uint8 and ``sigma`` (N,) m (None when the file has none)."""

    points: np.ndarray
    faces: np.ndarray
    grey: np.ndarray
    sigma: np.ndarray | None


def read_ply(path, *, sigma: bool = False) -> tuple:
    """(vertices (N, 3), triangles (F, 3)) of a PLY written by :func:`write_ply`; with ``sigma``,
    also the vertices' sigmas (N,) m (None when the file has none)."""
    s = read_surface(path)
    return (s.points, s.faces, s.sigma) if sigma else (s.points, s.faces)


def read_surface(path) -> PlySurface:
    """Everything a PLY written by :func:`write_ply` holds, checked."""
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise PlyError(f"{path}: not a PLY file")
    header = [line for line in data[:end].decode("ascii", "replace").splitlines() if not line.startswith("comment")]
    try:
        counts = {line.split()[1]: int(line.split()[2]) for line in header if line.startswith("element ")}
    except (IndexError, ValueError):
        counts = {}
    properties = [line for line in header if line.startswith("property")]
    if (set(counts) != {"vertex", "face"} or "format binary_little_endian 1.0" not in header
            or properties not in (PLY_PROPERTIES, WITH_SIGMA) or min(counts.values()) < 0):
        raise PlyError(f"{path}: not a uw-stereo PLY (binary x y z float, red green blue uchar, [sigma float,] "
                       f"triangles)")
    dtype = np.dtype(_vertex_dtype(properties == WITH_SIGMA))
    body = data[end + len(b"end_header\n"):]
    if len(body) != dtype.itemsize * counts["vertex"] + 13 * counts["face"]:
        raise PlyError(f"{path}: truncated or padded ({len(body)} bytes of data for {counts['vertex']} "
                                  f"vertices and {counts['face']} triangles)")
    vertex = np.frombuffer(body, dtype=dtype, count=counts["vertex"])
    face = np.frombuffer(body, dtype=[("n", "u1"), ("v", "<i4", 3)], count=counts["face"], offset=vertex.nbytes)
    if np.any(face["n"] != 3) or np.any((face["v"] < 0) | (face["v"] >= counts["vertex"])):
        raise PlyError(f"{path}: a face is not a triangle of the file's {counts['vertex']} vertices")
    if not np.all(np.isfinite(vertex["xyz"])):
        bad = int(np.flatnonzero(~np.all(np.isfinite(vertex["xyz"]), axis=1))[0])
        raise PlyError(f"{path}: vertex {bad} holds NaN or infinite coordinates")
    sigmas = vertex["sigma"].astype(float) if "sigma" in dtype.names else None
    if sigmas is not None and np.any(sigmas < 0):
        raise PlyError(f"{path}: a vertex has a negative sigma")
    return PlySurface(vertex["xyz"].astype(float), face["v"].astype(np.int64), vertex["rgb"][:, 0].copy(), sigmas)

