"""Checkerboard inner-corner detection, coarse to fine, in a canonical corner order.

The board is found on a copy of the image reduced by an integer factor to at most
`COARSE_SIDE_PX` pixels (OpenCV's `findChessboardCorners`, then `findChessboardCornersSB` if
that fails; a finer copy when the squares come out too small), which keeps detection fast on
2-megapixel images; the corners are refined with `cornerSubPix` on that copy and then at full
resolution, in a window of a third of the corner spacing (at most 11 px). Measured by
bench/bench_intrinsics.py on rendered 1920x1200 views: 13 ms per view and 0.030 px RMS corner
error, against 0.9 s and 0.130 px for `findChessboardCornersSB` with `CALIB_CB_ACCURACY` at
full resolution, and against 1-8 s (same 0.030 px) for `findChessboardCorners` +
`cornerSubPix` at full resolution. So SB serves only as the fallback finder and to measure a
board's real size. A sub-grid of a larger board (which `findChessboardCorners` accepts, e.g.
8x6 inside 9x6) is refused as a wrong board size.

Corner order: OpenCV returns the grid row by row but may start at any of the grid's corners
(and, for a square board, run along either axis). The result is re-ordered to the one
arrangement that (a) is right-handed in the image, as `Checkerboard.object_points()` is when
the board's printed face looks at the camera (x to the right, y down), and (b) of those, puts
the first corner (object point 0) nearest the image's top-left pixel. Detections of the same
board in the two cameras of a stereo rig therefore agree unless the board is turned by about
45 degrees or more, where two grid corners are equally near the top-left.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.vision.detect.gray import to_gray
from calbench.vision.targets import Checkerboard

COARSE_SIDE_PX = 1000
"""Longest side of the scaled-down copy the board is searched in."""

MIN_COARSE_SPACING_PX = 10.0
"""Below this corner spacing in the reduced copy, the board is searched at a finer scale."""

_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE


@dataclass(frozen=True)
class ChessboardDetection:
    """found: whether every inner corner was located; corners: (cols*rows, 2) float64 pixels
    in the order of `board.object_points()` (None when not found); reason: why not (None
    when found)."""

    found: bool
    corners: NDArray[np.float64] | None = None
    reason: str | None = None


def _reduce(gray: NDArray[np.uint8], factor: int) -> NDArray[np.uint8]:
    if factor <= 1:
        return gray
    return cv2.resize(  # type: ignore[return-value]
        gray, None, fx=1.0 / factor, fy=1.0 / factor, interpolation=cv2.INTER_AREA
    )


def canonical_order(grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """Re-order a (rows, cols, 2) corner grid to the canonical order of this module's docstring.

    Returns the grid flattened to (rows*cols, 2), row-major (x fastest).
    """
    rows, cols = grid.shape[:2]
    candidates = [grid, grid[::-1, ::-1], grid[:, ::-1], grid[::-1, :]]
    if rows == cols:
        candidates += [g.transpose(1, 0, 2) for g in candidates]
    best, best_d = None, np.inf
    for g in candidates:
        quad = np.array([g[0, 0], g[0, -1], g[-1, -1], g[-1, 0]])
        x, y = quad[:, 0], quad[:, 1]
        signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        d = float(np.hypot(*g[0, 0]))
        if signed_area > 0 and d < best_d:
            best, best_d = g, d
    assert best is not None, "one of a grid's orderings is right-handed"
    return best.reshape(-1, 2).astype(np.float64)


def _find_coarse(gray: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.float32] | None:
    ok, corners = cv2.findChessboardCorners(gray, size, flags=_FIND_FLAGS)
    if ok:
        return corners.reshape(-1, 2)  # type: ignore[return-value]
    ok, corners = cv2.findChessboardCornersSB(gray, size, flags=_SB_FLAGS)
    return corners.reshape(-1, 2) if ok else None  # type: ignore[return-value]


def _visible_board_size(gray: NDArray[np.uint8], board: Checkerboard) -> tuple[int, int] | None:
    """The inner-corner size of the largest checkerboard `findChessboardCornersSB` sees (with
    CALIB_CB_LARGER), stated the way round `board` is; None when it sees none."""
    ok, _, meta = cv2.findChessboardCornersSBWithMeta(
        gray, (3, 3), flags=cv2.CALIB_CB_LARGER | _SB_FLAGS
    )
    if not ok or meta is None:
        return None
    a, b = sorted(meta.shape[:2], reverse=board.cols >= board.rows)
    return int(a), int(b)


def _why_not_found(gray: NDArray[np.uint8], board: Checkerboard) -> str:
    size = _visible_board_size(gray, board)
    if size is None:
        return "board not found"
    if set(size) != {board.rows, board.cols}:
        return (
            f"board not found: wrong board size? expected {board.cols}x{board.rows} inner "
            f"corners, the image shows a checkerboard of {size[0]}x{size[1]} (or part of one)"
        )
    return "board not found: the board is only partly visible or too blurred"


def _sample(gray: NDArray[np.float32], q: NDArray[np.float64]) -> NDArray[np.float64]:
    h, w = gray.shape
    u = np.clip(np.rint(q[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.rint(q[:, 1]).astype(int), 0, h - 1)
    return gray[v, u].astype(np.float64)


def _continues(gray: NDArray[np.float32], p, out, along, contrast: float) -> bool:
    """Whether the squares just outside a row of points p (K, 2) alternate like a board's.

    One step beyond a board's last inner corners lies its outer edge, with uniform margin or
    background outside; beyond a sub-grid lies another row of corners, with alternating dark
    and light squares outside. Samples a third of a step out and either side along the row.
    """
    q = p + out / 3.0
    signed = _sample(gray, q + along / 3.0) - _sample(gray, q - along / 3.0)
    strong = np.abs(signed) > 0.15 * contrast
    flips = np.sign(signed[1:]) != np.sign(signed[:-1])
    return bool(np.mean(strong) >= 0.8 and np.mean(flips) >= 0.8)


def extends_beyond(gray: NDArray[np.uint8], grid: NDArray[np.float64]) -> bool:
    """Whether the checkerboard continues past an edge of the (rows, cols, 2) corner grid.

    OpenCV's `findChessboardCorners` accepts a sub-grid of a larger board (8x6 inside a 9x6
    board); each edge of the grid is tested with `_continues`, against the contrast of the
    squares inside the grid. A cheap screen: `detect_chessboard` confirms a positive with SB.
    """
    g = cv2.GaussianBlur(gray, (0, 0), 1.0).astype(np.float32)
    h, w = g.shape
    ex = np.gradient(grid, axis=1)
    ey = np.gradient(grid, axis=0)
    centres = (grid[:-1, :-1] + grid[1:, 1:]) / 2.0
    squares = _sample(g, centres.reshape(-1, 2))
    contrast = float(np.percentile(squares, 90) - np.percentile(squares, 10))
    edges = [
        (grid[:, -1] + ex[:, -1], ex[:, -1], ey[:, -1]),
        (grid[:, 0] - ex[:, 0], -ex[:, 0], ey[:, 0]),
        (grid[-1] + ey[-1], ey[-1], ex[-1]),
        (grid[0] - ey[0], -ey[0], ex[0]),
    ]
    for p, out, along in edges:
        q = p + out / 3.0
        inside = (q[:, 0] > 2) & (q[:, 0] < w - 3) & (q[:, 1] > 2) & (q[:, 1] < h - 3)
        if inside.sum() >= 3 and _continues(g, p[inside], out[inside], along[inside], contrast):
            return True
    return False


def _corner_spacing(grid: NDArray[np.floating]) -> float:
    along_x = np.linalg.norm(np.diff(grid, axis=1), axis=2)
    along_y = np.linalg.norm(np.diff(grid, axis=0), axis=2)
    return float(min(along_x.min(), along_y.min()))


def refine_corners(gray: NDArray[np.uint8], grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """Refine a (rows, cols, 2) corner grid to sub-pixel precision at full resolution.

    `cv2.cornerSubPix` with a window of about a third of the smallest corner spacing (so the
    window never reaches a neighbouring corner), iterated to 0.001 px.
    """
    half = int(np.clip(_corner_spacing(grid) / 3.0, 2, 11))
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
    pts: NDArray[np.float32] = grid.reshape(-1, 1, 2).astype(np.float32)
    pts = cv2.cornerSubPix(gray, pts, (half, half), (-1, -1), criteria)  # type: ignore[assignment]
    return pts.reshape(grid.shape).astype(np.float64)


def detect_chessboard(image: NDArray[np.uint8], board: Checkerboard) -> ChessboardDetection:
    """Find the inner corners of `board` in an image (uint8 (H, W) grey or (H, W, 3) BGR).

    Returns a ChessboardDetection with corners (cols*rows, 2) in pixels (pixel (0, 0) is the
    centre of the top-left pixel) in the order of `board.object_points()` and the canonical
    orientation of the module docstring, or found=False with a reason ("board not found",
    "board not found: wrong board size? ..."). Never raises for an image without a board.
    """
    gray = to_gray(image)
    size = (board.cols, board.rows)
    # An integer reduction factor: INTER_AREA is then a plain box average, and fast.
    factor = int(np.ceil(max(gray.shape) / COARSE_SIDE_PX))
    small = _reduce(gray, factor)
    search, coarse = small, _find_coarse(small, size)
    if coarse is not None and factor >= 2 and _corner_spacing(
        coarse.reshape(board.rows, board.cols, 2)
    ) < MIN_COARSE_SPACING_PX:
        # Squares too small in the reduced copy to place every corner on the right junction.
        finer = _reduce(gray, factor // 2)
        again = _find_coarse(finer, size)
        if again is not None:
            search, coarse = finer, again
    if coarse is None and factor >= 2:
        # A board too small to be found in the reduced copy; the classic detector is skipped
        # here as it can take seconds on a large image without the board.
        ok, corners = cv2.findChessboardCornersSB(gray, size, flags=_SB_FLAGS)
        search, coarse = (gray, corners.reshape(-1, 2)) if ok else (small, None)  # type: ignore[assignment]
    if coarse is None:
        return ChessboardDetection(False, None, _why_not_found(small, board))
    coarse_grid = refine_corners(
        search, coarse.astype(np.float64).reshape(board.rows, board.cols, 2)
    )
    if extends_beyond(search, coarse_grid):
        # A second opinion, only for suspects: clutter beside a board can look like more
        # squares; the SB detector measures the board's real size.
        visible = _visible_board_size(small, board)
        if visible is not None and set(visible) != {board.rows, board.cols}:
            seen = (
                f"the image shows a larger checkerboard of {visible[0]}x{visible[1]}"
                if visible[0] * visible[1] > board.n_points
                else "its squares continue beyond the corners found"
            )
            return ChessboardDetection(
                False,
                None,
                f"board not found: wrong board size? expected {board.cols}x{board.rows} inner "
                f"corners, {seen}",
            )
    # Pixel centres map as u_full = (u_small + 0.5) * f - 0.5.
    f = gray.shape[1] / search.shape[1]
    grid = refine_corners(gray, (coarse_grid + 0.5) * f - 0.5)
    return ChessboardDetection(True, canonical_order(grid), None)
