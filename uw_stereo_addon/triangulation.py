"""Triangulation of stereo matches with the exact refractive rays.

``triangulate_midpoint``: the midpoint of the closest approach of the two rays in water (exact
back-projection through both housings), and the gap between the rays as a quality figure. Inputs are
ORIGINAL (underwater) pixels; everything is in the left camera (rig) frame, metres.
"""

from __future__ import annotations

import numpy as np

from .arrays import check_last_dim
from .rig import StereoRig


def triangulate_midpoint(rig: StereoRig, left_px, right_px) -> tuple[np.ndarray, np.ndarray]:
    """Pixel pairs (..., 2) -> points (..., 3) m in the left frame and ray gaps (...) m.
    NaN where a pixel has no ray or the rays are parallel."""
    ql, qr = check_last_dim(left_px, 2, "left_px"), check_last_dim(right_px, 2, "right_px")
    a = rig.left.backproject(ql)
    b = rig.right.backproject(qr)
    # the right rays in the left frame: X_left = R^T (X_right - T)
    ob = rig.left_from_right(b.origins)
    db = b.directions @ rig.R
    oa, da = a.origins, a.directions
    w = oa - ob
    A, B, C = (da * da).sum(-1), (da * db).sum(-1), (db * db).sum(-1)
    D, E = (da * w).sum(-1), (db * w).sum(-1)
    den = A * C - B * B
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-15, (B * E - C * D) / den, np.nan)
        t = np.where(den > 1e-15, (A * E - B * D) / den, np.nan)
    pa = oa + s[..., None] * da
    pb = ob + t[..., None] * db
    return (pa + pb) / 2, np.linalg.norm(pa - pb, axis=-1)
