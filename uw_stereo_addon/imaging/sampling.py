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
    inside = np.isfinite(x) & np.isfinite(y) & (x >= 0) & (y >= 0) & (x <= w - 1) & (y <= h - 1)
    x0 = np.clip(np.floor(np.where(inside, x, 0)), 0, w - 2).astype(int)
    y0 = np.clip(np.floor(np.where(inside, y, 0)), 0, h - 2).astype(int)
    fx, fy = np.where(inside, x, 0) - x0, np.where(inside, y, 0) - y0
    v = ((image[y0, x0] * (1 - fx) + image[y0, x0 + 1] * fx) * (1 - fy)
         + (image[y0 + 1, x0] * (1 - fx) + image[y0 + 1, x0 + 1] * fx) * fy)
    return np.where(inside, v, np.nan)
