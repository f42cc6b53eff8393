"""Snell's law in vector form, and the rays every housing type hands back.

Shared by the port types (:mod:`.ports`, :mod:`.dome`): a port turns rays in air (inside the
housing, from the centre of projection) into rays in the outside medium, and back.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Rays(NamedTuple):
    """Rays in water, camera frame: ``origins`` (..., 3) m on the outer glass surface (the centre of
    projection when there is no port), unit ``directions`` (..., 3), and ``valid`` (...) False where
    the pixel has no ray (distortion not invertible, ray misses the port, total internal reflection);
    invalid entries are NaN."""

    origins: np.ndarray
    directions: np.ndarray
    valid: np.ndarray


def refract(directions: np.ndarray, normal: np.ndarray, ratio: float):
    """Vector Snell's law at a surface with unit ``normal`` (pointing along the propagation).

    :param directions: unit incident directions (..., 3), with directions . normal > 0.
    :param normal: one unit normal (3,) for every ray (a plane), or one per ray (..., 3) (a sphere).
    :param ratio: n_incident / n_transmitted.
    :returns: (transmitted unit directions (..., 3), ok mask (...)); ok is False (and the direction
        NaN) on total internal reflection.
    """
    normal = np.asarray(normal)
    cos_i = directions @ normal if normal.ndim == 1 else np.einsum("...i,...i->...", directions, normal)
    sin2_t = ratio * ratio * (1.0 - cos_i * cos_i)
    ok = sin2_t <= 1.0
    cos_t = np.sqrt(np.where(ok, 1.0 - sin2_t, np.nan))
    out = ratio * directions + (cos_t - ratio * cos_i)[..., None] * normal
    return out, ok


def invalid_to_nan(rays: Rays) -> Rays:
    """The same rays with NaN origins and directions wherever ``valid`` is False."""
    nan = ~rays.valid[..., None]
    return Rays(np.where(nan, np.nan, rays.origins), np.where(nan, np.nan, rays.directions), rays.valid)
