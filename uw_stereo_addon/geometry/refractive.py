"""Exact refractive camera: a :class:`PinholeCamera` behind a housing port (a :class:`FlatPort`, a
:class:`DomePort`, or a shared flat interface turned into one flat port per camera), or in air.

Back-projection (pixel -> ray in water): undistort to a ray in air, then the port traces it through
its glass (closed form for every port type). Forward projection (point in water -> pixel): the port
finds the ray in air that reaches the point (a 1-D monotone solve in the plane that holds the whole
light path: see :mod:`.ports` and :mod:`.dome`), then the pinhole images that ray. Both are exact to
rounding: project(backproject(px)) reproduces px to ~1e-12 px. This class holds no per-type code:
every port answers the same methods (docs/architecture.md, "Ports").

Frames: everything is in the camera frame (OpenCV, metres); pixels are OpenCV (0, 0 = centre of the
top-left pixel).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..io.arrays import check_last_dim
from .camera import PinholeCamera
from .dome import DomePort
from .ports import FlatPort
from .snell import Rays, refract

__all__ = ["Port", "Projection", "Rays", "RefractiveCamera", "paraxial_magnification", "refract"]

#: A housing port of any type: what :class:`RefractiveCamera` and every layer above accept.
Port = FlatPort | DomePort


class Projection(NamedTuple):
    """``pixels`` (..., 2) and ``valid`` (...). Pixels are NaN where the point cannot be imaged at all
    (inside or behind the port, beyond the critical angle, behind the camera); they are finite but
    ``valid`` is False where the point lies outside the field of view (outside the sensor, or so far
    off-axis that the distortion polynomial would fold it back onto the sensor)."""

    pixels: np.ndarray
    valid: np.ndarray


def paraxial_magnification(port) -> float:
    """How much ``port`` magnifies the image near the optical axis: the change of the ray tangent in
    air over its change outside, between the axial ray and one 0.001 off it (~n_water / n_air for a
    flat port, ~1 for a dome; a decentred dome also turns the axial ray, which the difference
    ignores). The start of fits that absorb the housing into a pinhole, and of first board poses."""
    v = np.array([[0.0, 0.0, 1.0], [0.001, 0.0, 1.0]])
    w = port.trace(v / np.linalg.norm(v, axis=1, keepdims=True)).directions
    tangents = w[:, :2] / w[:, 2:]
    return float(0.001 / np.linalg.norm(tangents[1] - tangents[0]))


@dataclass(frozen=True, kw_only=True, eq=False)
class RefractiveCamera:
    """A pinhole camera behind a housing port (:data:`Port`); ``port=None`` is a camera in air."""

    pinhole: PinholeCamera
    port: Port | None = None

    @property
    def image_size(self) -> tuple[int, int]:
        return self.pinhole.image_size

    def equals(self, other: "RefractiveCamera") -> bool:
        """Exact equality of every parameter."""
        if not isinstance(other, RefractiveCamera) or not self.pinhole.equals(other.pinhole):
            return False
        if self.port is None or other.port is None:
            return self.port is None and other.port is None
        return self.port.equals(other.port)

    @property
    def axis(self) -> np.ndarray:
        """The direction (3,) along which this camera's depths are measured: the port's axis (a flat
        port's normal), the optical axis without a port."""
        return np.array([0.0, 0.0, 1.0]) if self.port is None else self.port.axis

    @property
    def water_depth_m(self) -> float:
        """Depth along :attr:`axis` (m) beyond which every point is outside the housing (0 in air)."""
        return 0.0 if self.port is None else self.port.water_depth_m

    def in_water(self, points_cam) -> np.ndarray:
        """True where points (..., 3), camera frame, m, are in front of the camera and outside its
        housing (beyond the outer glass)."""
        P = check_last_dim(points_cam, 3, "points_cam")
        return (P[..., 2] > 0) if self.port is None else self.port.in_water(P)

    def describe_port(self) -> str:
        """The housing in one line for a user."""
        return "in air (no housing)" if self.port is None else self.port.describe()

    # ------------------------------------------------------------------ pixel -> ray
    def backproject(self, pixels) -> Rays:
        """Pixels (..., 2) -> rays in water (see :class:`Rays`), camera frame, metres."""
        v = self.pinhole.backproject(pixels)
        if self.port is None:
            valid = np.all(np.isfinite(v), axis=-1)
            return Rays(np.where(valid[..., None], np.zeros_like(v), np.nan), v, valid)
        return self.port.trace(v)

    # ------------------------------------------------------------------ point -> pixel
    def air_directions(self, points_cam) -> np.ndarray:
        """Points in water (..., 3), camera frame, metres -> unit directions (..., 3) of the rays in
        air (inside the housing) that reach them; NaN where no ray can (see :class:`Projection`)."""
        P = check_last_dim(points_cam, 3, "points_cam")
        if self.port is None:
            with np.errstate(invalid="ignore"):
                return np.where((P[..., 2] > 0)[..., None], P / np.linalg.norm(P, axis=-1, keepdims=True),
                                np.nan)
        return self.port.air_directions(P)

    def project(self, points_cam) -> Projection:
        """Points in water (..., 3), camera frame, metres -> :class:`Projection` (pixels, valid)."""
        v = self.air_directions(points_cam)
        px = self.pinhole.project(v)
        finite = np.all(np.isfinite(px), axis=-1)
        inside = self.pinhole.in_image(np.where(finite[..., None], px, -1.0)) & self.pinhole.in_view(v)
        return Projection(px, finite & inside)
