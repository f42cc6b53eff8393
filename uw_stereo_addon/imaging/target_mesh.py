"""What every target is drawn with: polygon meshes in the target frame (metres; the printed side
faces -z), their four materials, and the error of a target that makes no sense.

Mesh materials: 0 white, 1 black, 2 grey, 3 textured (a non-repeating procedural texture that
dense matching can lock on to).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UWStereoError

WHITE, BLACK, GREY, TEXTURED = 0, 1, 2, 3



class TargetSpecError(UWStereoError, ValueError):
    """A target spec string or target dimensions that make no sense."""



@dataclass(frozen=True)
class TargetMesh:
    """Vertices (V, 3) m in the target frame, faces (lists of vertex indices, counter-clockwise seen
    from the printed side) and a material index per face."""

    vertices: np.ndarray
    faces: list
    materials: np.ndarray

    @staticmethod
    def join(parts: list["TargetMesh"]) -> "TargetMesh":
        verts, faces, mats, base = [], [], [], 0
        for p in parts:
            verts.append(p.vertices)
            faces += [np.asarray(f) + base for f in p.faces]
            mats.append(p.materials)
            base += len(p.vertices)
        return TargetMesh(np.concatenate(verts), faces, np.concatenate(mats))



def cell_grid_mesh(dark: np.ndarray, cell_m: float, origin=(0.0, 0.0)) -> TargetMesh:
    """Coplanar square cells (z = 0) of a binary pattern ``dark`` (rows, cols) of cells ``cell_m``
    across, the top-left cell's outer corner at ``origin`` (x, y)."""
    rows, cols = dark.shape
    gx, gy = np.meshgrid(origin[0] + np.arange(cols + 1) * cell_m, origin[1] + np.arange(rows + 1) * cell_m)
    vertices = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=-1)
    cc, rr = np.meshgrid(np.arange(cols), np.arange(rows))
    v0 = (rr * (cols + 1) + cc).ravel()
    quads = np.stack([v0, v0 + cols + 1, v0 + cols + 2, v0 + 1], axis=-1)  # faces -z
    return TargetMesh(vertices, list(quads), np.where(dark.ravel(), BLACK, WHITE))



def disk_mesh(centre, radius: float, material: int, z: float = 0.0, segments: int = 96) -> TargetMesh:
    """A flat polygonal disk facing -z (area-exact radius: the polygon's area equals the circle's)."""
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    r = radius * np.sqrt(2 * np.pi / (segments * np.sin(2 * np.pi / segments)))
    ring = np.stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), np.full(segments, z)], axis=-1)
    return TargetMesh(ring, [np.arange(segments)[::-1]], np.array([material]))



def rect(x0, y0, x1, y1, material, z=0.0) -> TargetMesh:
    v = np.array([[x0, y0, z], [x0, y1, z], [x1, y1, z], [x1, y0, z]])
    return TargetMesh(v, [np.arange(4)], np.array([material]))



def corners(x0, y0, x1, y1) -> np.ndarray:
    return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])

