"""Small array helpers shared by the core: argument shape checks that name the argument."""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError


def check_last_dim(a, n: int, name: str) -> np.ndarray:
    """Return ``a`` as a float array whose last dimension is ``n``; raise :class:`ShapeError` naming
    ``name`` otherwise. Leading dimensions are free (broadcast by the caller)."""
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ShapeError(f"{name}: expected an array of shape (..., {n}), got shape {arr.shape}")
    return arr


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors (..., k) scaled to unit length along the last axis."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)
