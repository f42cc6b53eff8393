"""Sampling images at sub-pixel positions, exactly: the photometric fits (measurement/photometric.py)
and the dense refinement (reconstruction/refinement.py) compare intensities at projected points.

Pixels are OpenCV's (0, 0 = the centre of the top-left pixel).
"""

from __future__ import annotations

import numpy as np


def sample_bilinear(image: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Bilinear intensities of ``image`` (H, W) at ``px`` (N, 2) (NaN outside the image). Exact to
    any sub-pixel position (cv2.remap quantises positions to 1/32 px, which would stall the
    photometric fits' finite differences and lock the dense refinement's fits to that grid)."""
    h, w = image.shape
    x, y = px[:, 0], px[:, 1]
    with np.errstate(invalid="ignore"):  # NaN positions compare False: outside
        inside = (x >= 0) & (y >= 0) & (x <= w - 1) & (y <= h - 1)
    x, y = np.where(inside, x, 0.0), np.where(inside, y, 0.0)
    x0, y0 = np.minimum(x.astype(np.intp), w - 2), np.minimum(y.astype(np.intp), h - 2)  # floors: x, y >= 0
    dtype = np.result_type(image.dtype, np.float32)  # float32 images give float32 intensities (1e-5 grey levels)
    fx, fy = (x - x0).astype(dtype), (y - y0).astype(dtype)
    flat = image.ravel()
    i = y0 * w + x0
    top = flat.take(i) + (flat.take(i + 1) - flat.take(i)) * fx
    bottom = flat.take(i + w) + (flat.take(i + w + 1) - flat.take(i + w)) * fx
    return np.where(inside, top + (bottom - top) * fy, np.nan)
