"""Calibration and test targets as exact geometry: their 3-D feature points and the coloured
polygons that draw them (used by the Blender scene generator and by detection).

Target frame (metres): the target lies in its z = 0 plane (two-plane targets also in x = 0), x along
the columns, y along the rows, feature point (0, 0) at the origin; the printed side faces -z (towards
a camera that looks along +z at a target with identity pose). This is OpenCV's object-point
convention for chessboards: corner (i, j) is at (i * square, j * square, 0).

Spec strings (also used on the command line and in the UI):

- ``chessboard:COLSxROWS:SQUARE_MM``: COLS x ROWS inner corners, e.g. ``chessboard:9x6:40``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import UWStereoError


class TargetSpecError(UWStereoError, ValueError):
    """A target spec string or target dimensions that make no sense."""


@dataclass(frozen=True, kw_only=True)
class Chessboard:
    """Chessboard with ``cols`` x ``rows`` inner corners, ``square_m`` squares and a white margin of
    ``margin_squares`` squares all round (OpenCV's detectors need the white border)."""

    cols: int
    rows: int
    square_m: float
    margin_squares: float = 1.0

    def __post_init__(self):
        if self.cols < 2 or self.rows < 2:
            raise TargetSpecError(f"chessboard: needs at least 2x2 inner corners, got {self.cols}x{self.rows}")
        if self.cols == self.rows:
            raise TargetSpecError("chessboard: cols and rows must differ, or the board's orientation is ambiguous")
        if not (self.square_m > 0 and np.isfinite(self.square_m)):
            raise TargetSpecError(f"chessboard: square size must be positive, got {self.square_m} m")

    @property
    def spec(self) -> str:
        return f"chessboard:{self.cols}x{self.rows}:{self.square_m * 1e3:g}"

    @property
    def points(self) -> np.ndarray:
        """Inner corners (rows * cols, 3), row-major (OpenCV's order), metres."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=-1) * self.square_m

    @property
    def outline(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the whole board including the margin, metres."""
        s, m = self.square_m, self.margin_squares
        return (-s * (1 + m), -s * (1 + m), s * (self.cols + m), s * (self.rows + m))

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The printed board as exact geometry: vertices (V, 3) m on a grid, quads (F, 4) (vertex
        indices, counter-clockwise seen from the printed side, -z) and ``dark`` (F,) True for the
        black squares. The (cols + 1) x (rows + 1) squares are surrounded by the white margin; the
        top-left square is black."""
        m = int(np.ceil(self.margin_squares))
        s = self.square_m
        c = np.arange(-m, self.cols + m + 2)  # grid lines, in squares, of cells from -m to cols + m
        r = np.arange(-m, self.rows + m + 2)
        gx, gy = np.meshgrid((c - 1.0) * s, (r - 1.0) * s)
        vertices = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=-1)
        nc = len(c)
        cc, rr = np.meshgrid(np.arange(nc - 1), np.arange(len(r) - 1))
        v0 = (rr * nc + cc).ravel()
        quads = np.stack([v0, v0 + nc, v0 + nc + 1, v0 + 1], axis=-1)  # -z facing winding
        ci, ri = cc.ravel() - m, rr.ravel() - m  # square indices; 0..cols, 0..rows on the checker
        dark = (ci >= 0) & (ci <= self.cols) & (ri >= 0) & (ri <= self.rows) & ((ci + ri) % 2 == 0)
        return vertices, quads, dark

    def to_dict(self) -> dict:
        return {"type": "chessboard", "spec": self.spec, "cols": self.cols, "rows": self.rows,
                "square_m": self.square_m, "margin_squares": self.margin_squares}


def parse_target(spec: str) -> Chessboard:
    """A target from its spec string (see the module docstring)."""
    parts = spec.strip().split(":")
    try:
        kind = parts[0].lower()
        if kind == "chessboard" and len(parts) == 3:
            cols, rows = (int(v) for v in parts[1].lower().split("x"))
            return Chessboard(cols=cols, rows=rows, square_m=float(parts[2]) * 1e-3)
    except ValueError:
        pass
    raise TargetSpecError(
        f"target spec '{spec}': expected e.g. 'chessboard:9x6:40' (inner corners cols x rows, square in mm)")
