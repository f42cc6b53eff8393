"""Test scenes with known shape, for measurements and dense surfaces: the specimen plate (cones and
spherical domes on a textured plate, the shapes of barnacles and anemones) and a textured height
field. Exact geometry in the target frame (metres; targets.py gives the frame and spec strings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .target_mesh import TEXTURED, TargetMesh, TargetSpecError, corners, rect


@dataclass(frozen=True, kw_only=True)
class Specimens:
    """The specimen plate of O'Byrne et al. 2016: cones (barnacles) and spherical domes (anemones) on a flat plate
    (z = 0); the specimens rise towards the camera (-z). Dimensions in metres."""

    plate_m: tuple = (0.40, 0.30)
    cones: tuple = ((0.08, 0.08, 0.025, 0.03), (0.32, 0.22, 0.025, 0.03))  # (x, y, height, base radius)
    domes: tuple = ((0.20, 0.08, 0.025, 0.04), (0.09, 0.21, 0.035, 0.045), (0.24, 0.20, 0.040, 0.05))

    @property
    def spec(self) -> str:
        return "specimens"

    @property
    def heights_m(self) -> np.ndarray:
        return np.array([c[2] for c in self.cones] + [d[2] for d in self.domes])

    @property
    def points(self) -> np.ndarray:
        """Apexes (cones, then domes), then the centres of their bases, metres."""
        items = list(self.cones) + list(self.domes)
        apex = np.array([[x, y, -hgt] for x, y, hgt, _ in items])
        base = np.array([[x, y, 0.0] for x, y, _, _ in items])
        return np.concatenate([apex, base])

    @property
    def outline(self) -> np.ndarray:
        return corners(0.0, 0.0, *self.plate_m)

    def height(self, x, y) -> np.ndarray:
        """z (m, negative = towards the camera) of the plate's surface at target-frame x, y (m): the
        highest specimen there (cones linear to their apex, domes spherical caps), else the plate (0)."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        top = np.zeros(np.broadcast(x, y).shape)
        for cx, cy, hgt, radius in self.cones:
            top = np.maximum(top, hgt * (1.0 - np.hypot(x - cx, y - cy) / radius))
        for cx, cy, hgt, radius in self.domes:
            sphere = (radius**2 + hgt**2) / (2 * hgt)
            inside = np.maximum(sphere**2 - (x - cx) ** 2 - (y - cy) ** 2, 0.0)
            top = np.maximum(top, np.sqrt(inside) - (sphere - hgt))
        return -top

    def top_errors(self, points: np.ndarray, radius_m: float = 0.003) -> np.ndarray:
        """How far a reconstructed surface lies above each specimen's top: (K,) m, cones then domes,
        the median over ``points`` (N, 3) m (target frame) within ``radius_m`` of the apex (seen
        from above) of the true surface's z minus theirs (negative: the top is rounded off; NaN
        where no point is that near)."""
        errors = []
        for x, y, _, _ in list(self.cones) + list(self.domes):
            near = points[np.hypot(points[:, 0] - x, points[:, 1] - y) < radius_m]
            errors.append(np.median(self.height(near[:, 0], near[:, 1]) - near[:, 2]) if len(near) else np.nan)
        return np.array(errors)

    def base_ring(self, index: int, margin_m: float = 0.020, count: int = 8) -> np.ndarray:
        """Plate points (M <= count, 3) m around specimen ``index`` (cones, then domes), ``margin_m``
        beyond its base: where a user clicks its base plane. Points on another specimen (within 5
        mm of it) or within 10 mm of the plate's edge are left out."""
        items = list(self.cones) + list(self.domes)
        x, y, _, radius = items[index]
        a = np.radians(np.arange(count) * 360.0 / count + 180.0 / count)
        ring = np.column_stack([x + (radius + margin_m) * np.cos(a), y + (radius + margin_m) * np.sin(a),
                                np.zeros(count)])
        free = np.all([np.hypot(ring[:, 0] - ox, ring[:, 1] - oy) > r + 0.005 for ox, oy, _, r in items], axis=0)
        inside = np.all((ring[:, :2] > 0.01) & (ring[:, :2] < np.array(self.plate_m) - 0.01), axis=1)
        return ring[free & inside]

    def mesh(self, segments: int = 64, rings: int = 16) -> TargetMesh:
        parts = [rect(0.0, 0.0, *self.plate_m, TEXTURED, z=0.0)]
        a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
        for x, y, hgt, radius in self.cones:
            base = np.stack([x + radius * np.cos(a), y + radius * np.sin(a), np.full(segments, -1e-4)], -1)
            verts = np.vstack([base, [[x, y, -hgt]]])
            faces = [np.array([(i + 1) % segments, i, segments]) for i in range(segments)]
            parts.append(TargetMesh(verts, faces, np.full(segments, TEXTURED)))
        for x, y, hgt, radius in self.domes:
            R = (radius**2 + hgt**2) / (2 * hgt)  # sphere radius of a cap of this base and height
            theta = np.linspace(np.arcsin(radius / R), 0.0, rings + 1)[:-1]
            ring_r, ring_z = R * np.sin(theta), -(R * np.cos(theta) - (R - hgt))
            ring_z[0] = -1e-4
            verts = np.concatenate([np.stack([x + rr * np.cos(a), y + rr * np.sin(a), np.full(segments, zz)], -1)
                                    for rr, zz in zip(ring_r, ring_z)] + [np.array([[x, y, -hgt]])])
            faces = []
            for k in range(rings - 1):
                for i in range(segments):
                    j = (i + 1) % segments
                    faces.append(np.array([k * segments + j, k * segments + i, (k + 1) * segments + i,
                                           (k + 1) * segments + j]))
            top = rings * segments
            faces += [np.array([(rings - 1) * segments + (i + 1) % segments, (rings - 1) * segments + i, top])
                      for i in range(segments)]
            parts.append(TargetMesh(verts, faces, np.full(len(faces), TEXTURED)))
        return TargetMesh.join(parts)

    def to_dict(self) -> dict:
        return {"type": "specimens", "spec": self.spec, "plate_m": list(self.plate_m),
                "cones": [list(c) for c in self.cones], "domes": [list(d) for d in self.domes],
                "fields": "cones/domes: x_m, y_m, height_m, base_radius_m"}


@dataclass(frozen=True, kw_only=True)
class Surface:
    """A textured height field over a square of ``size_m``: z(x, y) = -sum of Gaussian bumps
    (towards the camera), exact at every mesh vertex; :meth:`height` gives it anywhere."""

    size_m: float
    resolution: int = 96

    BUMPS = ((0.3, 0.35, 0.08, 0.18), (0.7, 0.6, 0.05, 0.12), (0.45, 0.75, -0.03, 0.1))  # x, y, amp, width (/size)

    def __post_init__(self):
        if not (np.isfinite(self.size_m) and self.size_m > 0):
            raise TargetSpecError(f"surface: size must be positive, got {self.size_m * 1e3:g} mm")

    @property
    def spec(self) -> str:
        return f"surface:{self.size_m * 1e3:g}"

    def height(self, x, y) -> np.ndarray:
        """z (m, negative = towards the camera) of the surface at target-frame x, y (m)."""
        u, v = np.asarray(x) / self.size_m, np.asarray(y) / self.size_m
        z = sum(a * np.exp(-((u - cx) ** 2 + (v - cy) ** 2) / (2 * w * w)) for cx, cy, a, w in self.BUMPS)
        return -z * self.size_m

    def _grid(self, n: int) -> np.ndarray:
        g = np.linspace(0.0, self.size_m, n)
        gx, gy = np.meshgrid(g, g)
        return np.stack([gx.ravel(), gy.ravel(), self.height(gx, gy).ravel()], axis=-1)

    @property
    def points(self) -> np.ndarray:
        return self._grid(21)

    @property
    def outline(self) -> np.ndarray:
        return corners(0.0, 0.0, self.size_m, self.size_m)

    def mesh(self) -> TargetMesh:
        n = self.resolution + 1
        cc, rr = np.meshgrid(np.arange(n - 1), np.arange(n - 1))
        v0 = (rr * n + cc).ravel()
        quads = np.stack([v0, v0 + n, v0 + n + 1, v0 + 1], axis=-1)
        return TargetMesh(self._grid(n), list(quads), np.full(len(quads), TEXTURED))

    def to_dict(self) -> dict:
        return {"type": "surface", "spec": self.spec, "size_m": self.size_m,
                "bumps": [list(b) for b in self.BUMPS],
                "height": "z = -size * sum(amp * exp(-((x/size - cx)^2 + (y/size - cy)^2) / (2 width^2)))"}

