"""One flat interface shared by both cameras: an aquarium or flume wall, a tank, a calm water surface.

The cameras are in air (no housings) and look through the same plane-parallel glass (thickness 0
for a bare water surface). The interface is given ONCE, in the rig frame (the left camera's OpenCV
frame, metres):

- ``normal``: unit normal pointing from the cameras into the water;
- ``distance_m``: the inner (air-side) glass surface is the plane {X : normal . X = distance_m};
- ``glass_thickness_m``, ``n_air``, ``n_glass``, ``n_water``: as for a :class:`~.ports.FlatPort`.

Each camera then sees it as its own :class:`~.ports.FlatPort` (:meth:`FlatInterface.port_for`), so
every layer above works with it unchanged; a calibration estimates its 3 parameters (2 for the
normal, 1 for the distance) instead of 2 x 3 for two ports.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import HousingGeometryError
from .ports import (
    UNIT_TOLERANCE,
    FlatPort,
    check_distances,
    check_indices,
    distance_tilt_text,
    flat_port_from_world_plane,
    tangents_normal,
)


@dataclass(frozen=True, kw_only=True, eq=False)
class FlatInterface:
    """A flat interface in the rig frame (see the module docstring for every field)."""

    normal: np.ndarray
    distance_m: float
    glass_thickness_m: float
    n_air: float = 1.0
    n_glass: float = 1.49
    n_water: float = 1.333

    kind = "flat"
    #: What a calibration estimates of the interface: the tangents a, b of its normal's tilt about y
    #: and x in the rig frame, and its distance (m) from the left camera.
    FREE = ("tilt_a", "tilt_b", "distance_m")

    def free_values(self) -> np.ndarray:
        """The values (3,) of :attr:`FREE`."""
        n = self.normal
        return np.array([n[0] / n[2], n[1] / n[2], self.distance_m])

    def with_free(self, values) -> "FlatInterface":
        """The same interface with the :attr:`FREE` parameters set to ``values`` (distance clipped at 0)."""
        a, b, d = (float(v) for v in values)
        return replace(self, normal=tangents_normal(a, b), distance_m=max(d, 0.0))

    def __post_init__(self):
        n = np.array(self.normal, dtype=float).ravel()
        if n.shape != (3,) or not np.all(np.isfinite(n)) or abs(float(np.linalg.norm(n)) - 1.0) > UNIT_TOLERANCE:
            raise HousingGeometryError(f"normal: expected a unit vector (3,) in the rig frame, got {self.normal!r}")
        check_distances(self, ("distance_m", "glass_thickness_m"))
        check_indices(self)
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)

    def equals(self, other) -> bool:
        """Exact equality of every parameter."""
        return isinstance(other, FlatInterface) and np.array_equal(self.normal, other.normal) and all(
            getattr(self, k) == getattr(other, k)
            for k in ("distance_m", "glass_thickness_m", "n_air", "n_glass", "n_water"))

    def port_for(self, R=None, T=None) -> FlatPort:
        """The interface as the flat port of a camera with ``X_cam = R @ X_rig + T`` (T in m): the
        left camera without them (identity, 0), the right one with the rig's (R, T)."""
        R = np.eye(3) if R is None else R
        T = np.zeros(3) if T is None else T
        return flat_port_from_world_plane(R, T, self.normal, self.distance_m, self.glass_thickness_m,
                                          n_air=self.n_air, n_glass=self.n_glass, n_water=self.n_water)

    @property
    def tilt_deg(self) -> float:
        """Angle between the interface's normal and the left camera's optical axis, degrees."""
        return float(np.degrees(np.arccos(np.clip(self.normal[2], -1.0, 1.0))))

    def estimate_text(self, parameters: dict, prefix: str = "interface", truth: "FlatInterface | None" = None) -> str:
        """The calibrated distance and tilt with 1 sigma from a calibration's ``parameters``, mm and
        deg, and the truth where given."""
        return distance_tilt_text(parameters, prefix, "distance_m",
                                  None if truth is None else (truth.distance_m, truth.tilt_deg))

    def describe(self) -> str:
        """The interface in one line for a user (mm, deg)."""
        return (f"shared flat interface {self.distance_m * 1e3:.1f} mm from the left camera, "
                f"t={self.glass_thickness_m * 1e3:.1f} mm, {self.tilt_deg:.2f} deg off its axis, "
                f"n_glass={self.n_glass:.4f}, n_water={self.n_water:.4f}")

    def to_dict(self) -> dict:
        """The rig file's ``interface`` block (docs/file-formats.md)."""
        return {"type": self.kind, "normal": self.normal.tolist(), "distance_m": self.distance_m,
                "glass_thickness_m": self.glass_thickness_m, "n_air": self.n_air, "n_glass": self.n_glass,
                "n_water": self.n_water}
