"""Circle-grid detection, symmetric and asymmetric, through OpenCV's `cv2.findCirclesGrid`.

1. OpenCV finds and orders the grid (its blob detector, with the area limits opened up so that
   large dots of a 2-megapixel image are kept; then its default detector and the clustering
   search where that fails).
2. Each centre is then re-measured as the intensity-weighted centroid of its dot
   (`dotgrid.weighted_centre`: grey levels scaled between the paper around the dot and its ink,
   in the box of the dot's Otsu component), which is sub-pixel and insensitive to a threshold,
   where OpenCV's is the centroid of a thresholded blob averaged over thresholds. Both are the
   centroid of the imaged disc, which perspective and distortion move off the image of the
   circle's centre: the calibration removes that by `vision.intrinsics.corrected_centroids`
   (`vision.stereo.calibrate_camera_views` with the board's dot radius).
3. Order: OpenCV returns a symmetric grid in any of its symmetric orderings, and the
   asymmetric grid (symmetric under a half turn) in either of two. The result is re-ordered
   the way `chessboard.canonical_order` does (right-handed in the image as
   `CircleGrid.object_points()` is, point 0 nearest the image's top-left pixel), but when one
   corner dot of a symmetric grid is marked, at least ORIGIN_AREA_RATIO times the area of each
   other corner's (over the squared local spacing, for perspective; ROS-Industrial's "modified
   circle grid"), the arrangement with that dot as point 0 is taken, so the board frame is the
   same in every view.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.vision.detect.detection import BoardDetection
from calbench.vision.detect.dotgrid import ORIGIN_AREA_RATIO, dot_mask, weighted_centre
from calbench.vision.detect.gray import to_gray
from calbench.vision.targets import CircleGrid


def _blob_detector() -> cv2.SimpleBlobDetector:
    p = cv2.SimpleBlobDetector_Params()  # type: ignore[attr-defined]
    p.minArea, p.maxArea = 10.0, 1e6
    p.filterByConvexity = False
    return cv2.SimpleBlobDetector_create(p)  # type: ignore[attr-defined]


SUBGRID_MATCH = 0.3
"""A dot within this many local spacings of a grid line's continuation counts as one more dot."""


def _refine(gray: NDArray[np.uint8], centres: NDArray[np.float64]):
    """Intensity-weighted centres (N, 2) px and areas (N,) px of the dots at `centres` (OpenCV's
    centre kept, area NaN, where no dark component lies under it), and the centroids (M, 2) px
    of every dark component of the image."""
    mask = dot_mask(gray)
    _, labels, stats, blobs = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = gray.shape
    out, areas = centres.copy(), np.full(len(centres), np.nan)
    for k, (u, v) in enumerate(centres):
        lab = labels[min(max(int(round(v)), 0), h - 1), min(max(int(round(u)), 0), w - 1)]
        if lab == 0:
            continue
        x, y, bw, bh, area = (int(s) for s in stats[lab])
        c = weighted_centre(gray, (x, y, bw, bh), True)
        if np.hypot(*(c - centres[k])) < 0.5 * max(bw, bh):
            out[k], areas[k] = c, float(area)
    return out, areas, blobs[1:]


def _continues(grid: NDArray[np.float64], blobs: NDArray[np.float64]) -> bool:
    """Whether dots continue the (rows, cols, 2) grid past one of its edges (a sub-grid of a
    larger board, which `findCirclesGrid` accepts): along most of an edge a dark component lies
    where the grid lines, continued one step, predict the next dot."""
    if len(blobs) == 0:
        return False
    for g in (grid, grid[::-1], grid.transpose(1, 0, 2), grid.transpose(1, 0, 2)[::-1]):
        step = g[0] - g[1]
        pred = g[0] + step
        d = np.min(np.linalg.norm(pred[:, None, :] - blobs[None, :, :], axis=2), axis=1)
        if np.mean(d < SUBGRID_MATCH * np.linalg.norm(step, axis=1)) >= 0.8:
            return True
    return False


def _arrangements(grid: NDArray[np.float64], square: bool, asymmetric: bool):
    """The orderings (rows, cols, 2) of a grid that are right-handed in the image."""
    cands = [grid, grid[::-1, ::-1]]
    if not asymmetric:
        cands += [grid[:, ::-1], grid[::-1, :]]
        if square:
            cands += [g.transpose(1, 0, 2) for g in cands]
    keep = []
    for k, g in enumerate(cands):
        quad = np.array([g[0, 0], g[0, -1], g[-1, -1], g[-1, 0]])
        x, y = quad[:, 0], quad[:, 1]
        if asymmetric or 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0:
            keep.append((k, g))
    return keep, len(cands)


def _marked_corner(grid: NDArray[np.float64], areas: NDArray[np.float64]) -> int | None:
    """Flat index (into the (rows, cols) grid) of a marked corner dot, or None."""
    rows, cols = grid.shape[:2]
    a = areas.reshape(rows, cols)
    size = {}
    for r, c in ((0, 0), (0, cols - 1), (rows - 1, 0), (rows - 1, cols - 1)):
        nb = [grid[r, c + (1 if c == 0 else -1)], grid[r + (1 if r == 0 else -1), c]]
        step = np.mean([np.linalg.norm(q - grid[r, c]) for q in nb])
        size[r * cols + c] = a[r, c] / step**2
    if any(np.isnan(s) for s in size.values()):
        return None
    big = max(size, key=lambda k: size[k])
    others = [s for k, s in size.items() if k != big]
    return big if size[big] >= ORIGIN_AREA_RATIO * max(others) else None


def _order(points: NDArray[np.float64], areas: NDArray[np.float64], board: CircleGrid):
    """Re-order OpenCV's points (N, 2) (and areas) to the module docstring's arrangement."""
    rows, cols = board.rows, board.cols
    grid = points.reshape(rows, cols, 2)
    idx = np.arange(rows * cols).reshape(rows, cols, 1).astype(np.float64)
    keep, _ = _arrangements(np.concatenate([grid, idx], axis=2), rows == cols, board.asymmetric)
    marked = None if board.asymmetric else _marked_corner(grid, areas)
    best, best_d = None, np.inf
    for _, g in keep:
        if g.shape[:2] != (rows, cols):
            continue
        order = g[..., 2].astype(int).ravel()
        d = 0.0 if marked is not None and order[0] == marked else float(np.hypot(*g[0, 0, :2]))
        if marked is not None and order[0] != marked:
            d = np.inf
        if d < best_d:
            best, best_d = order, d
    return best


def _why_not_found(gray: NDArray[np.uint8], board: CircleGrid) -> str:
    n = len(_blob_detector().detect(gray))
    kind = "asymmetric" if board.asymmetric else "symmetric"
    want = f"a {board.cols}x{board.rows} {kind} circle grid has {board.n_points}"
    if n == 0:
        return "board not found: no dark dots in the image"
    if n > board.n_points:
        return (
            f"board not found: wrong grid size? the image shows {n} dots, {want}; check "
            "--cols/--rows (and circles vs acircles)"
        )
    return (
        f"board not found: {n} dots seen, {want}: the grid is partly hidden or cut by the "
        "image's edge, or the grid size is wrong"
    )


def _find(gray: NDArray[np.uint8], board: CircleGrid, flags: int):
    """OpenCV's grid (N, 1, 2) or None. Its search is brittle (one grey level can flip it):
    its default blob detector and the clustering search are tried when the first fails."""
    for extra, detector in ((0, _blob_detector()), (0, None), (cv2.CALIB_CB_CLUSTERING, None)):
        kwargs = {} if detector is None else {"blobDetector": detector}
        ok, found = cv2.findCirclesGrid(  # type: ignore[call-overload]
            gray, (board.cols, board.rows), flags=flags | extra, **kwargs
        )
        if ok and found is not None:
            return found
    return None


def detect_circlegrid(image: NDArray[np.uint8], board: CircleGrid) -> BoardDetection:
    """Find every circle of `board` in an image (uint8 (H, W) grey or (H, W, 3) BGR; dark
    circles on light paper).

    Returns a `BoardDetection` with all cols*rows centres (the intensity-weighted centroids of
    the imaged dots, px) in the order of the module docstring, or found=False with the reason
    (how many dots the image shows against the grid's count). Never raises for an image without
    the board.
    """
    gray = to_gray(image)
    flags = cv2.CALIB_CB_ASYMMETRIC_GRID if board.asymmetric else cv2.CALIB_CB_SYMMETRIC_GRID
    centres = _find(gray, board, flags)
    for factor in (2, 4):
        # OpenCV's grid search fails on very large dots (a print scanned at 10 px/mm): look
        # again in a reduced copy, and refine the centres at full resolution below
        if centres is not None or min(gray.shape) < 240 * factor:
            break
        small = cv2.resize(gray, None, fx=1.0 / factor, fy=1.0 / factor,
                           interpolation=cv2.INTER_AREA)  # fmt: skip
        found = _find(small, board, flags)  # type: ignore[arg-type]
        if found is not None:
            centres = (found.reshape(-1, 2) + 0.5) * factor - 0.5
    if centres is None:
        return BoardDetection.missing(_why_not_found(gray, board))
    points, areas, blobs = _refine(gray, centres.reshape(-1, 2).astype(np.float64))
    if not board.asymmetric and _continues(points.reshape(board.rows, board.cols, 2), blobs):
        return BoardDetection.missing(
            f"board not found: wrong grid size? the dots continue beyond the {board.cols}x"
            f"{board.rows} grid found; check --cols/--rows"
        )
    order = _order(points, areas, board)
    if order is None:
        return BoardDetection.missing("board not found: the circle grid is mirrored in the image")
    return BoardDetection.of(board, np.arange(board.n_points), points[order])
