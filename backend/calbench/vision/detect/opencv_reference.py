"""OpenCV's own pipeline for each board, as the reference calbench is measured against.

What a user of OpenCV alone would write, with its defaults: ChArUco, `CharucoDetector
.detectBoard` and `CharucoBoard.matchImagePoints`; circle grids, `findCirclesGrid` with its
default blob detector (centres are the blob centroids, with no correction); checkerboards,
`findChessboardCorners` + `cornerSubPix` (11 x 11). The board points are in OpenCV's own board
frame (origin at a corner), which only moves the poses; `calibrateCamera` with default flags then
gives the camera. Used by the tests and bench/bench_boards.py, never by the calibration itself.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.vision.detect.gray import to_gray
from calbench.vision.targets import Board, CharucoTarget, Checkerboard, CircleGrid

OpenCVView = tuple[NDArray[np.float32], NDArray[np.float32]]
"""Board points (N, 3) and image points (N, 2), float32, as calibrateCamera takes them."""


def opencv_detect(image: NDArray[np.uint8], board: Board) -> OpenCVView | None:
    """OpenCV's detection of a ChArUco board, circle grid or checkerboard; None if not found."""
    gray = to_gray(image)
    if isinstance(board, CharucoTarget):
        cv_board = board.cv_board()
        corners, ids, _, _ = cv2.aruco.CharucoDetector(cv_board).detectBoard(gray)
        if ids is None or len(ids) < 6:
            return None
        obj, img = cv_board.matchImagePoints(corners, ids)  # type: ignore[call-overload]
        return obj.reshape(-1, 3).astype(np.float32), img.reshape(-1, 2).astype(np.float32)
    if isinstance(board, CircleGrid):
        flags = cv2.CALIB_CB_ASYMMETRIC_GRID if board.asymmetric else cv2.CALIB_CB_SYMMETRIC_GRID
        ok, centres = cv2.findCirclesGrid(gray, (board.cols, board.rows), flags=flags)
        if not ok:
            return None
        obj = np.column_stack([board.object_points()[:, :2], np.zeros(board.n_points)])
        return obj.astype(np.float32), centres.reshape(-1, 2).astype(np.float32)
    if isinstance(board, Checkerboard):
        ok, corners = cv2.findChessboardCorners(gray, (board.cols, board.rows))
        if not ok:
            return None
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), crit)
        return board.object_points().astype(np.float32), corners.reshape(-1, 2).astype(np.float32)
    raise TypeError(f"no OpenCV reference pipeline for {type(board).__name__}")


def opencv_calibrate(
    views: Sequence[OpenCVView | None], image_size: tuple[int, int]
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], int]:
    """`calibrateCamera` (default flags) on the found views: (RMS px, K (3, 3), dist (5,),
    number of views used)."""
    found = [v for v in views if v is not None]
    rms, K, dist, _, _ = cv2.calibrateCamera(
        [o for o, _ in found], [u for _, u in found], image_size, None, None
    )
    return float(rms), np.asarray(K, np.float64), np.asarray(dist, np.float64).ravel(), len(found)
