"""Calibration and test targets as exact geometry: their 3-D feature points and the mesh that draws
them (the Blender scene generator builds exactly this mesh, so the ground truth needs no
assumptions about texture sampling).

Target frame (metres): the printed side faces -z (towards a camera looking along +z at a target
with identity pose), x along the columns, y along the rows (down in the image of such a camera).

Spec strings (the command line, the UI and ground_truth.json use them):

==============================  =============================================================
``chessboard:COLSxROWS:SQ_MM``  COLS x ROWS inner corners, squares SQ_MM; points: the inner
                                corners, row-major, corner (i, j) at (i, j, 0) * square (OpenCV)
``charuco:COLSxROWS:SQ_MM``     COLS x ROWS squares with 4x4 ArUco markers (DICT_4X4_50, side
                                0.75 square) in the white squares, as cv2.aruco.CharucoBoard;
                                points: the inner corners in OpenCV's CharucoBoard frame
                                (origin at the board's outer top-left corner)
``twoplane:COLSxROWS:SQ_MM``    a right-angle 3-D target: chessboard COLSxROWS and a second one of
                                (COLS-2)x(ROWS-2) on two planes meeting at 90 deg along a
                                vertical spine (the y axis), each at 45 deg to the z axis, the
                                concave corner facing the camera; points: the first board's
                                corners, then the second's (each in OpenCV order)
``circles:COLSxROWS:SP_MM``     COLS x ROWS dark circles (diameter half the spacing SP_MM) on
                                white; points: the circle centres, row-major
``scalebar:LENGTH_MM``          two 2x2-checker targets (60 mm) LENGTH_MM apart on a grey bar;
                                points: the two target centres
``specimens``                   a 400 x 300 mm textured plate with two cones 25 mm high
                                (barnacles) and domes 25, 35 and 40 mm high (anemones); points:
                                the apexes, then the centres of their bases (on the plate)
``surface:SIZE_MM``             a textured height field SIZE_MM square (bumps up to 8 % of its
                                size); points: a 21 x 21 grid of surface points
==============================  =============================================================

Meshes and materials: target_mesh.py; the specimen plate and the height field: specimens.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .specimens import Specimens, Surface
from .target_mesh import BLACK, GREY, WHITE, TargetMesh, TargetSpecError, cell_grid_mesh, corners, disk_mesh, rect


@dataclass(frozen=True, kw_only=True)
class Chessboard:
    """Chessboard with ``cols`` x ``rows`` inner corners, ``square_m`` squares, a white margin of
    ``margin_squares`` squares all round (OpenCV's detectors need it); the top-left square black."""

    cols: int
    rows: int
    square_m: float
    margin_squares: int = 1

    def __post_init__(self):
        _check_grid("chessboard", self.cols, self.rows, self.square_m, minimum=2)
        if self.cols == self.rows:
            raise TargetSpecError("chessboard: cols and rows must differ, or the board's orientation is ambiguous")

    @property
    def spec(self) -> str:
        return f"chessboard:{self.cols}x{self.rows}:{self.square_m * 1e3:g}"

    @property
    def points(self) -> np.ndarray:
        """Inner corners (rows * cols, 3), row-major (OpenCV's order), metres."""
        return _grid_points(self.cols, self.rows, self.square_m)

    @property
    def outline(self) -> np.ndarray:
        """The 4 corners (4, 3) of the whole board including the margin, metres."""
        s, m = self.square_m, self.margin_squares
        return corners(-s * (1 + m), -s * (1 + m), s * (self.cols + m), s * (self.rows + m))

    def mesh(self) -> TargetMesh:
        m = self.margin_squares
        r, c = np.mgrid[-m:self.rows + 1 + m, -m:self.cols + 1 + m]
        dark = (r >= 0) & (r <= self.rows) & (c >= 0) & (c <= self.cols) & ((r + c) % 2 == 0)
        return cell_grid_mesh(dark, self.square_m, (-(1 + m) * self.square_m,) * 2)

    def to_dict(self) -> dict:
        return {"type": "chessboard", "spec": self.spec, "cols": self.cols, "rows": self.rows,
                "square_m": self.square_m, "margin_squares": self.margin_squares}


def _transform(mesh: TargetMesh, M: np.ndarray) -> TargetMesh:
    return TargetMesh(mesh.vertices @ M[:3, :3].T + M[:3, 3], mesh.faces, mesh.materials)


@dataclass(frozen=True, kw_only=True)
class TwoPlane:
    """Two chessboards on planes at right angles (the right-angle target of [1]): board A
    (cols x rows) and board B ((cols - 2) x (rows - 2), so a detector tells them apart), each at
    45 deg to the z axis, meeting along the y axis (the spine), printed sides facing the camera."""

    cols: int
    rows: int
    square_m: float

    def __post_init__(self):
        _check_grid("twoplane", self.cols, self.rows, self.square_m, minimum=5)
        if self.cols == self.rows:
            raise TargetSpecError("twoplane: cols and rows must differ, or the boards' orientation is ambiguous")

    @property
    def spec(self) -> str:
        return f"twoplane:{self.cols}x{self.rows}:{self.square_m * 1e3:g}"

    @property
    def boards(self) -> tuple[Chessboard, Chessboard]:
        return (Chessboard(cols=self.cols, rows=self.rows, square_m=self.square_m),
                Chessboard(cols=self.cols - 2, rows=self.rows - 2, square_m=self.square_m))

    def board_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """4x4 target_from_board of each board: A left of the spine (x < 0), B right of it (x > 0);
        the spine is the farthest line (z = 0), the free edges come towards the camera (z < 0);
        rows centred on y = 0."""
        c = s = np.sqrt(0.5)
        out = []
        for board, x_axis, edge in ((self.boards[0], np.array([c, 0.0, s]), "max"),
                                    (self.boards[1], np.array([c, 0.0, -s]), "min")):
            y_axis = np.array([0.0, 1.0, 0.0])
            M = np.eye(4)
            M[:3, :3] = np.stack([x_axis, y_axis, np.cross(x_axis, y_axis)], axis=1)
            x0, y0, _ = board.outline.min(axis=0)
            x1, y1, _ = board.outline.max(axis=0)
            hinge_x = x1 if edge == "max" else x0
            M[:3, 3] = -M[:3, :3] @ np.array([hinge_x, (y0 + y1) / 2, 0.0])
            out.append(M)
        return tuple(out)

    @property
    def points(self) -> np.ndarray:
        return np.concatenate([b.points @ M[:3, :3].T + M[:3, 3] for b, M in zip(self.boards, self.board_matrices())])

    @property
    def outline(self) -> np.ndarray:
        return np.concatenate([b.outline @ M[:3, :3].T + M[:3, 3] for b, M in zip(self.boards, self.board_matrices())])

    def mesh(self) -> TargetMesh:
        return TargetMesh.join([_transform(b.mesh(), M) for b, M in zip(self.boards, self.board_matrices())])

    def to_dict(self) -> dict:
        a, b = self.boards
        return {"type": "twoplane", "spec": self.spec, "boards": [a.to_dict(), b.to_dict()],
                "target_from_board": [M.tolist() for M in self.board_matrices()]}


@dataclass(frozen=True, kw_only=True)
class Charuco:
    """ChArUco board of ``cols`` x ``rows`` squares (cv2.aruco.CharucoBoard, DICT_4X4_50, markers
    0.75 of a square), with a white margin of one square."""

    cols: int
    rows: int
    square_m: float

    CELLS_PER_SQUARE = 8  # a 4x4 marker with its 1-cell border is 6 cells: 0.75 of a square

    def __post_init__(self):
        _check_grid("charuco", self.cols, self.rows, self.square_m, minimum=3)
        n_markers = (self.cols * self.rows) // 2
        if n_markers > 50:
            raise TargetSpecError(f"charuco: {self.cols}x{self.rows} squares need {n_markers} markers, "
                                  f"DICT_4X4_50 has 50")

    @property
    def spec(self) -> str:
        return f"charuco:{self.cols}x{self.rows}:{self.square_m * 1e3:g}"

    def cv2_board(self):
        """The matching cv2.aruco.CharucoBoard (for detection)."""
        import cv2

        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_m, 0.75 * self.square_m, dictionary)

    @property
    def points(self) -> np.ndarray:
        """Inner corners ((cols - 1) * (rows - 1), 3) in OpenCV's id order, metres."""
        return np.asarray(self.cv2_board().getChessboardCorners(), dtype=float).reshape(-1, 3)

    @property
    def outline(self) -> np.ndarray:
        s = self.square_m
        return corners(-s, -s, s * (self.cols + 1), s * (self.rows + 1))

    def mesh(self) -> TargetMesh:
        n = self.CELLS_PER_SQUARE
        image = self.cv2_board().generateImage((self.cols * n, self.rows * n), marginSize=0, borderBits=1)
        dark = np.pad(image < 128, n, constant_values=False)
        return cell_grid_mesh(dark, self.square_m / n, (-self.square_m, -self.square_m))

    def to_dict(self) -> dict:
        return {"type": "charuco", "spec": self.spec, "cols": self.cols, "rows": self.rows,
                "square_m": self.square_m, "dictionary": "DICT_4X4_50", "marker_m": 0.75 * self.square_m}


@dataclass(frozen=True, kw_only=True)
class CircleGrid:
    """Symmetric grid of ``cols`` x ``rows`` dark circles, ``spacing_m`` apart, diameter half the
    spacing, on a white plate with a margin of one spacing."""

    cols: int
    rows: int
    spacing_m: float

    def __post_init__(self):
        _check_grid("circles", self.cols, self.rows, self.spacing_m, minimum=3)
        if self.cols == self.rows:
            raise TargetSpecError("circles: cols and rows must differ, or the grid's orientation is ambiguous")

    @property
    def spec(self) -> str:
        return f"circles:{self.cols}x{self.rows}:{self.spacing_m * 1e3:g}"

    @property
    def points(self) -> np.ndarray:
        return _grid_points(self.cols, self.rows, self.spacing_m) + [0.0, 0.0, self.DISK_OFFSET_M]

    DISK_OFFSET_M = -1e-4  # the disks float 0.1 mm in front of the plate (no coplanar faces)

    @property
    def outline(self) -> np.ndarray:
        s = self.spacing_m
        return corners(-s, -s, s * self.cols, s * self.rows)

    def mesh(self) -> TargetMesh:
        s = self.spacing_m
        parts = [rect(-s, -s, s * self.cols, s * self.rows, WHITE)]
        parts += [disk_mesh(p, s / 4, BLACK, z=self.DISK_OFFSET_M) for p in self.points]
        return TargetMesh.join(parts)

    def to_dict(self) -> dict:
        return {"type": "circles", "spec": self.spec, "cols": self.cols, "rows": self.rows,
                "spacing_m": self.spacing_m, "diameter_m": self.spacing_m / 2}


@dataclass(frozen=True, kw_only=True)
class ScaleBar:
    """Two 2x2-checker targets ``length_m`` apart (centre to centre) on a grey bar, along x."""

    length_m: float
    target_m: float = 0.06

    def __post_init__(self):
        if not (np.isfinite(self.length_m) and self.length_m > self.target_m > 0):
            raise TargetSpecError(f"scalebar: length must exceed the {self.target_m * 1e3:g} mm targets, "
                                  f"got {self.length_m * 1e3:g} mm")

    @property
    def spec(self) -> str:
        return f"scalebar:{self.length_m * 1e3:g}"

    @property
    def points(self) -> np.ndarray:
        return np.array([[0.0, 0.0, 0.0], [self.length_m, 0.0, 0.0]])

    @property
    def outline(self) -> np.ndarray:
        h = self.target_m / 2
        return corners(-h, -h, self.length_m + h, h)

    def mesh(self) -> TargetMesh:
        h, q = self.target_m / 2, self.target_m / 4
        parts = [rect(h, -q / 2, self.length_m - h, q / 2, GREY)]
        for x in (0.0, self.length_m):
            checker = cell_grid_mesh(np.array([[True, False], [False, True]]), h, (x - h, -h))
            parts.append(checker)
        return TargetMesh.join(parts)

    def to_dict(self) -> dict:
        return {"type": "scalebar", "spec": self.spec, "length_m": self.length_m, "target_m": self.target_m}


def _check_grid(kind: str, cols: int, rows: int, size_m: float, *, minimum: int) -> None:
    if cols < minimum or rows < minimum:
        raise TargetSpecError(f"{kind}: needs at least {minimum}x{minimum}, got {cols}x{rows}")
    if not (size_m > 0 and np.isfinite(size_m)):
        raise TargetSpecError(f"{kind}: the size must be positive, got {size_m * 1e3:g} mm")


def _grid_points(cols: int, rows: int, step: float) -> np.ndarray:
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=-1) * step


_GRID_KINDS = {"chessboard": (Chessboard, "square_m"), "charuco": (Charuco, "square_m"),
               "twoplane": (TwoPlane, "square_m"),
               "circles": (CircleGrid, "spacing_m")}
SPEC_HELP = ("expected chessboard:9x6:40, charuco:11x8:40, twoplane:9x6:40, circles:7x5:40 (cols x rows, size in mm), "
             "scalebar:500, specimens or surface:400")


def parse_target(spec: str):
    """A target from its spec string (see the module docstring)."""
    parts = spec.strip().split(":")
    kind = parts[0].lower()
    try:
        if kind in _GRID_KINDS and len(parts) == 3:
            cls, size_name = _GRID_KINDS[kind]
            cols, rows = (int(v) for v in parts[1].lower().split("x"))
            return cls(cols=cols, rows=rows, **{size_name: float(parts[2]) * 1e-3})
        if kind == "scalebar" and len(parts) == 2:
            return ScaleBar(length_m=float(parts[1]) * 1e-3)
        if kind == "specimens" and len(parts) == 1:
            return Specimens()
        if kind == "surface" and len(parts) == 2:
            return Surface(size_m=float(parts[1]) * 1e-3)
    except ValueError as e:
        if isinstance(e, TargetSpecError):
            raise
    raise TargetSpecError(f"target spec '{spec}': {SPEC_HELP}")
