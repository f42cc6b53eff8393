"""Feature detection on target images with OpenCV, returning points in OpenCV pixels ((0, 0) is the
centre of the top-left pixel) in the order of the target's ``points``.

- chessboards: ``cv2.findChessboardCornersSB`` (accuracy mode). Its colour rule fixes the 180 deg
  ambiguity of our boards (one side even, one odd; black top-left square), in the opposite order to
  ``Chessboard.points``, so the corners are reversed here (checked on renders at every roll). The
  classic ``cv2.findChessboardCorners`` (adaptive threshold) and ``cv2.cornerSubPix`` check it, and
  are used where SB finds nothing or other corners: on the real dome-port set (low-contrast pool
  images, an 8x6 board) SB finds 10 of 47 boards, 3 of them on a grid shifted by a row or column,
  and the classic detector all 47 right. Its corner order may differ from SB's by a symmetry of the
  grid, which gives a valid board pose all the same (stereo pairs are made to agree in
  :mod:`..calibration.observations`);
- ChArUco: ``cv2.aruco.CharucoDetector`` for the ids, then ``cv2.cornerSubPix`` on every corner:
  OpenCV up to 4.12 returns ChArUco corners shifted by +0.5 px (opencv/opencv#25539, fixed in
  #28380); refining from them converges to the saddle point whatever the version, so the result is
  right with both;
- two-plane targets: board A, then board B with A's area painted white (so B is never found in A);
- circle grids: ``cv2.findCirclesGrid`` (symmetric); the centres of the imaged blobs, which are not
  the images of the circle centres (perspective and refraction bias, a fraction of a pixel).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .targets import Charuco, Chessboard, CircleGrid, TwoPlane

_SUBPIX_CRITERIA = (3, 100, 1e-4)  # cv2.TERM_CRITERIA_EPS | COUNT, 100 iterations, 1e-4 px


class Detection(NamedTuple):
    """``pixels`` (N, 2) of the detected feature points and ``ids`` (N,) their indices into the
    target's ``points``; empty arrays when nothing was found."""

    pixels: np.ndarray
    ids: np.ndarray

    @property
    def found(self) -> bool:
        return len(self.ids) > 0


def _none() -> Detection:
    return Detection(np.zeros((0, 2)), np.zeros(0, dtype=int))


def detect(image: np.ndarray, target) -> Detection:
    """Detect ``target``'s feature points in a grey image (H, W) uint8."""
    import cv2

    if isinstance(target, Chessboard):
        ok, corners = cv2.findChessboardCornersSB(image, (target.cols, target.rows), flags=cv2.CALIB_CB_ACCURACY)
        classic = _classic_chessboard(image, target)
        if ok:
            sb = corners.reshape(-1, 2)[::-1].astype(float)
            # SB orders the corners of our boards (black top-left square) last to first: reverse them.
            # It can also lock onto a grid shifted by a row or column (3 of 22 in-air images of the
            # real dome set, 2.6-5.7 px RMS after calibration): where the classic detector finds
            # other corners, it is the one to trust.
            if not classic.found or np.linalg.norm(sb[:, None] - classic.pixels[None], axis=-1).min(1).max() < 2.0:
                return Detection(sb, np.arange(target.cols * target.rows))
        return classic
    if isinstance(target, Charuco):
        corners, ids, _, _ = cv2.aruco.CharucoDetector(target.cv2_board()).detectBoard(image)
        if ids is None or len(ids) == 0:
            return _none()
        refined = cv2.cornerSubPix(image, corners.astype(np.float32), (5, 5), (-1, -1), _SUBPIX_CRITERIA)
        return Detection(refined.reshape(-1, 2).astype(float), ids.ravel().astype(int))
    if isinstance(target, TwoPlane):
        board_a, board_b = target.boards
        a = detect(image, board_a)
        if not a.found:
            return _none()
        masked = image.copy()
        centre = a.pixels.mean(axis=0)
        grow = max((board_a.cols + 1) / (board_a.cols - 1), (board_a.rows + 1) / (board_a.rows - 1))
        hull = cv2.convexHull((centre + (a.pixels - centre) * grow).astype(np.int32))
        cv2.fillConvexPoly(masked, hull, 255)
        b = detect(masked, board_b)
        if not b.found:
            return a
        return Detection(np.concatenate([a.pixels, b.pixels]), np.concatenate([a.ids, b.ids + len(a.ids)]))
    if isinstance(target, CircleGrid):
        ok, centres = cv2.findCirclesGrid(image, (target.cols, target.rows), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        if not ok:
            return _none()
        return Detection(centres.reshape(-1, 2).astype(float), np.arange(target.cols * target.rows))
    raise TypeError(f"no detector for {type(target).__name__} targets")


def _classic_chessboard(image: np.ndarray, target: Chessboard) -> Detection:
    """The classic chessboard detector and sub-pixel refinement (half window 0.4 of the closest
    corner spacing, 2-11 px), or nothing."""
    import cv2

    ok, corners = cv2.findChessboardCorners(image, (target.cols, target.rows),
                                            flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return _none()
    q = corners.reshape(-1, 2)
    gaps = np.linalg.norm(np.diff(q.reshape(target.rows, target.cols, 2), axis=1), axis=-1)
    half = int(np.clip(0.4 * gaps.min(), 2, 11))
    refined = cv2.cornerSubPix(image, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
    return Detection(refined.reshape(-1, 2)[::-1].astype(float), np.arange(target.cols * target.rows))
