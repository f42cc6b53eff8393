"""Feature detection on target images with OpenCV, returning points in OpenCV pixels ((0, 0) is the
centre of the top-left pixel) in the order of the target's ``points``.

- chessboards: ``cv2.findChessboardCornersSB`` (accuracy mode). Its colour rule fixes the 180 deg
  ambiguity of our boards (one side even, one odd; black top-left square), in the opposite order to
  ``Chessboard.points``, so the corners are reversed here (checked on renders at every roll);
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
        if not ok:
            return _none()
        # SB orders the corners of our boards (black top-left square) last to first: reverse them
        return Detection(corners.reshape(-1, 2)[::-1].astype(float), np.arange(target.cols * target.rows))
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
