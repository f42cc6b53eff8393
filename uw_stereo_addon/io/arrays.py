"""Small helpers shared by the core: argument shape checks and numbers read from files, each error
naming the argument or field."""

from __future__ import annotations

import math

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


def finite_number(value, name: str, error: type[Exception], *, text: bool = False) -> float:
    """``value`` (a JSON number; with ``text`` also a number written as text) as a finite float, or
    ``error`` naming the field ``name``. Booleans are not numbers; JSON integers have no size limit,
    so one too large for a float is named too."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str) if text else (int, float)):
        raise error(f"{name}: expected a finite number, got {value!r}")
    try:
        v = float(value)
    except ValueError:
        raise error(f"{name}: expected a finite number, got {value!r}") from None
    except OverflowError:
        raise error(f"{name}: expected a finite number, got an integer of {len(str(abs(value)))} digits") from None
    if not math.isfinite(v):
        raise error(f"{name}: expected a finite number, got {value!r}")
    return v
