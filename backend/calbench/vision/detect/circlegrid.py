"""Circle-grid detection, symmetric and asymmetric, through OpenCV's `cv2.findCirclesGrid`.

1. OpenCV finds and orders the grid (its default blob detector; where that fails, one with the
   area limits opened up so that large dots of a 2-megapixel image are kept, then the
   clustering search, then a reduced copy).
2. Each centre is then re-measured as the intensity-weighted centroid of its dot
   (`dotgrid.weighted_centre`: grey levels scaled between the paper around the dot and its ink,
   in the box of the dot's Otsu component), which is sub-pixel and insensitive to a threshold,
   where OpenCV's is the centroid of a thresholded blob averaged over thresholds. Both are the
   centroid of the imaged disc, which perspective and distortion move off the image of the
   circle's centre: the calibration removes that by `vision.intrinsics.corrected_centroids`
   (`vision.stereo.calibrate_camera_views` with the board's dot radius).
3. Order: OpenCV returns a symmetric grid in any of its symmetric orderings; an asymmetric
   grid with an odd number of rows has one ordering, one with an even number (symmetric under a
   half turn) comes in either of two, and OpenCV may also start it at the wrong row of a pair
   (`_asymmetric_order` keeps the labellings a homography to the board points confirms).
   A symmetric grid is re-ordered the way `chessboard.canonical_order` does (right-handed in
   the image as `CircleGrid.object_points()` is, point 0 nearest the top-left pixel), but when one
   corner dot of a symmetric grid is marked, at least ORIGIN_AREA_RATIO times the area of each
   other corner's (over the squared local spacing, for perspective; ROS-Industrial's "modified
   circle grid"), the arrangement with that dot as point 0 is taken, so the board frame is the
   same in every view.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from calbench.vision.detect.detection import BoardDetection
from calbench.vision.detect.dotgrid import ORIGIN_AREA_RATIO, dot_mask, weighted_centre
from calbench.vision.detect.gray import to_gray
from calbench.vision.targets import CircleGrid


def _blob_detector() -> cv2.SimpleBlobDetector:
    p = cv2.SimpleBlobDetector_Params()  # type: ignore[attr-defined]
    p.minArea, p.maxArea = 10.0, 1e6
    p.filterByConvexity = False
    return cv2.SimpleBlobDetector_create(p)  # type: ignore[attr-defined]


PARTIAL_DOT = 0.75
"""A dot whose mask component has less than this fraction of the grid's median area is only
partly in the mask; its intensity-weighted centre would be cut, so OpenCV's centre is kept."""

LABEL_MISFIT = 0.3
"""A labelling of an asymmetric grid is accepted when no point lies farther than this many dot
spacings from the homography fitted to it (a wrong labelling misplaces points by a spacing)."""

SUBGRID_MATCH = 0.3
"""A dot within this many local spacings of a grid line's continuation counts as one more dot."""


def _refine(gray: NDArray[np.uint8], centres: NDArray[np.float64]):
    """Intensity-weighted centres (N, 2) px and areas (N,) px of the dots at `centres` (OpenCV's
    centre kept, area NaN, where no dark component lies under it), and the centroids (M, 2) px
    of every dark component of the image."""
    mask = dot_mask(gray)
    _, _, _, blobs = cv2.connectedComponentsWithStats(mask, connectivity=8)
    # grown by a pixel, so that a dot's window (its box, plus 2 px in weighted_centre) holds
    # all of its blurred edge even where the threshold cut into it
    grown = cv2.dilate(mask, np.ones((3, 3), np.uint8))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(grown, connectivity=8)
    h, w = gray.shape
    out, areas = centres.copy(), np.full(len(centres), np.nan)
    under = [
        int(labels[min(max(int(round(v)), 0), h - 1), min(max(int(round(u)), 0), w - 1)])
        for u, v in centres
    ]
    shared = {lab for lab in under if under.count(lab) > 1}  # dots merged in the mask
    for k, lab in enumerate(under):
        if lab == 0 or lab in shared:
            continue
        x, y, bw, bh, area = (int(s) for s in stats[lab])
        c = weighted_centre(gray, (x, y, bw, bh), True)
        if np.hypot(*(c - centres[k])) < 0.5 * max(bw, bh):
            out[k], areas[k] = c, float(area)
    # a dot the mask caught only part of (a threshold near its grey level) has a cut window:
    # OpenCV's multi-threshold centre is kept for it
    partial = areas < PARTIAL_DOT * np.nanmedian(areas) if np.isfinite(areas).any() else areas > 0
    out[partial] = centres[partial]
    return out, areas, blobs[1:]


def _local_areas(gray: NDArray[np.uint8], centres: NDArray[np.float64]):
    """Areas (N,) px of the dots at `centres`, each measured in a window of its own (0.6 of
    the distance to its nearest neighbour each side, thresholded by Otsu there, so that uneven
    light or a dark background beside the paper do not merge it with its surroundings); NaN
    where no isolated dark component lies under a centre."""
    h, w = gray.shape
    nn = cKDTree(centres).query(centres, k=2)[0][:, 1]
    areas = np.full(len(centres), np.nan)
    for k, (u, v) in enumerate(centres):
        r = max(int(np.ceil(0.6 * nn[k])), 3)
        x0, y0 = max(int(round(u)) - r, 0), max(int(round(v)) - r, 0)
        x1, y1 = min(int(round(u)) + r + 1, w), min(int(round(v)) + r + 1, h)
        win = gray[y0:y1, x0:x1]
        _, mask = cv2.threshold(win, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
        _, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if len(stats) < 2:
            continue
        lab = 1 + int(np.argmin(np.linalg.norm(cents[1:] - (u - x0, v - y0), axis=1)))
        x, y, bw, bh, area = (int(q) for q in stats[lab])
        if x == 0 or y == 0 or x + bw >= win.shape[1] or y + bh >= win.shape[0]:
            continue  # touches the window's edge: not an isolated dot
        areas[k] = float(area)
    return areas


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


def _arrangements(grid: NDArray[np.float64], square: bool):
    """The orderings (rows, cols, ...) of a symmetric grid that are right-handed in the image."""
    cands = [grid, grid[::-1, ::-1], grid[:, ::-1], grid[::-1, :]]
    if square:
        cands += [g.transpose(1, 0, 2) for g in cands]
    keep = []
    for k, g in enumerate(cands):
        quad = np.array([g[0, 0], g[0, -1], g[-1, -1], g[-1, 0]])
        x, y = quad[:, 0], quad[:, 1]
        if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0:
            keep.append((k, g))
    return keep, len(cands)


def _marked_corner(grid: NDArray[np.float64], areas: NDArray[np.float64]) -> int | None:
    """Flat index (into the (rows, cols) grid) of a marked corner dot, or None (three of the
    four corner dots must have been measured)."""
    rows, cols = grid.shape[:2]
    a = areas.reshape(rows, cols)
    size = {}
    for r, c in ((0, 0), (0, cols - 1), (rows - 1, 0), (rows - 1, cols - 1)):
        nb = [grid[r, c + (1 if c == 0 else -1)], grid[r + (1 if r == 0 else -1), c]]
        step = np.mean([np.linalg.norm(q - grid[r, c]) for q in nb])
        size[r * cols + c] = a[r, c] / step**2
    seen = {k: v for k, v in size.items() if not np.isnan(v)}
    if len(seen) < 3:  # a corner dot too faint for the mask may be missing; not two
        return None
    big = max(seen, key=lambda k: seen[k])
    others = [v for k, v in seen.items() if k != big]
    return big if size[big] >= ORIGIN_AREA_RATIO * max(others) else None


def _homography_misfit(obj: NDArray[np.float64], uv: NDArray[np.float64]) -> float:
    """Largest distance (px) of a point from a homography fitted to all (obj (N, 2) board
    metres to uv (N, 2) px)."""
    H, _ = cv2.findHomography(obj, uv, 0)
    if H is None:
        return np.inf
    proj = cv2.perspectiveTransform(obj.reshape(-1, 1, 2), H).reshape(-1, 2)
    return float(np.max(np.linalg.norm(proj - uv, axis=1)))


def _asymmetric_order(points: NDArray[np.float64], board: CircleGrid):
    """Order of an asymmetric grid's points, or None: OpenCV's labelling of a grid of an even
    number of rows may start at either row of a pair, or run backwards, so each candidate
    labelling is tested by a homography to the board points (no point farther from it than
    LABEL_MISFIT of the dot spacing); of those that pass, the one whose point 0 is nearest the
    image's top-left pixel."""
    n, cols = board.n_points, board.cols
    ident = np.arange(n)
    cands = [ident, ident[::-1]]
    if board.rows % 2 == 0:
        pairs = ident.reshape(board.rows // 2, 2, cols)[:, ::-1].reshape(-1)
        cands += [pairs, pairs[::-1]]
    obj = board.object_points()[:, :2]
    spacing = float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))
    ok = [c for c in cands if _homography_misfit(obj, points[c]) < LABEL_MISFIT * spacing]
    if not ok:
        return None
    return min(ok, key=lambda c: float(np.hypot(*points[c[0]])))


def _order(points: NDArray[np.float64], areas: NDArray[np.float64], board: CircleGrid):
    """Re-order OpenCV's points (N, 2) (and areas) to the module docstring's arrangement."""
    if board.asymmetric:
        return _asymmetric_order(points, board)
    rows, cols = board.rows, board.cols
    grid = points.reshape(rows, cols, 2)
    idx = np.arange(rows * cols).reshape(rows, cols, 1).astype(np.float64)
    keep, _ = _arrangements(np.concatenate([grid, idx], axis=2), rows == cols)
    marked = _marked_corner(grid, areas)
    best, best_d = None, np.inf
    for _, g in keep:
        if g.shape[:2] != (rows, cols):
            continue
        order = g[..., 2].astype(int).ravel()
        if marked is not None:
            d = 0.0 if order[0] == marked else np.inf
        else:
            d = float(np.hypot(*g[0, 0, :2]))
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
    its default blob detector first (its limits keep clutter out), then one that keeps any
    dot size and the clustering search, each when the one before fails."""
    for extra, detector in ((0, None), (0, _blob_detector()), (cv2.CALIB_CB_CLUSTERING, None)):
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
    if not board.asymmetric and np.isnan(areas).any():  # for the origin mark: fill in locally
        areas = np.where(np.isnan(areas), _local_areas(gray, points), areas)
    if not board.asymmetric and _continues(points.reshape(board.rows, board.cols, 2), blobs):
        return BoardDetection.missing(
            f"board not found: wrong grid size? the dots continue beyond the {board.cols}x"
            f"{board.rows} grid found; check --cols/--rows"
        )
    order = _order(points, areas, board)
    if order is None:
        return BoardDetection.missing(
            "board not found: the circles found do not form the grid (mirrored, or OpenCV's "
            "labelling of them is inconsistent)"
        )
    return BoardDetection.of(board, np.arange(board.n_points), points[order])
