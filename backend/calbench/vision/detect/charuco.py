"""ChArUco board detection through OpenCV's `cv2.aruco.CharucoDetector` (no marker decoding of
our own): markers found and identified, the inner chessboard corners between them interpolated
and refined to sub-pixel, each corner with its id.

A view that sees only part of the board is kept: each corner carries its id, so the corners near
the image's edges (where the distortion is) count. A view is refused, with the reason, when it
gives fewer than MIN_CORNERS corners or when its corners all lie on one line of the board (they
fix no homography). When nothing is found the image is searched for what it does show, so the
message can say so: markers of another dictionary ("wrong --dictionary"), markers with ids
beyond the board's ("wrong board size"), or markers that do not sit where a board of this size
puts them (cols and rows swapped or wrong).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.vision.detect.detection import BoardDetection
from calbench.vision.detect.gray import to_gray
from calbench.vision.targets import ARUCO_DICTIONARIES, CharucoTarget, aruco_dictionary

MIN_CORNERS = 6
"""Fewest ChArUco corners a view is used with (a homography needs 4; 6 leave some redundancy)."""

LAYOUT_TOLERANCE = 0.25
"""Largest median distance, in marker sides, of a marker corner from where a homography fitted
to all markers puts it; beyond it the markers do not form this board."""

_PROBE_DICTIONARIES = (
    "DICT_4X4_1000",
    "DICT_5X5_1000",
    "DICT_6X6_1000",
    "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL",
    "DICT_APRILTAG_36H11",
    "DICT_APRILTAG_25H9",
    "DICT_APRILTAG_16H5",
    "DICT_APRILTAG_36H10",
    "DICT_ARUCO_MIP_36H12",
)
"""Dictionaries an image without the board's markers is searched for, to name what it shows."""


@lru_cache(maxsize=16)
def _detector(board: CharucoTarget) -> cv2.aruco.CharucoDetector:
    return cv2.aruco.CharucoDetector(board.cv_board())


def _family_name(family: str, max_id: int) -> str:
    """The smallest predefined dictionary of a family ("DICT_4X4_1000") holding id max_id."""
    stem = family.rsplit("_", 1)[0]
    sizes = sorted(
        int(n.rsplit("_", 1)[1])
        for n in ARUCO_DICTIONARIES
        if n.rsplit("_", 1)[0] == stem and n.rsplit("_", 1)[1].isdigit()
    )
    fit = next((s for s in sizes if s > max_id), None)
    return f"{stem}_{fit}" if fit is not None else family


def _other_dictionary(gray: NDArray[np.uint8], board: CharucoTarget) -> str | None:
    """What other dictionary's markers the image shows, as a phrase, or None."""
    own = board.dictionary.split("_")[1]  # e.g. "6X6"
    best: tuple[int, str, int] | None = None
    for name in _PROBE_DICTIONARIES:
        if name.split("_")[1] == own:
            continue
        det = cv2.aruco.ArucoDetector(aruco_dictionary(name))
        _, ids, _ = det.detectMarkers(gray)
        n = 0 if ids is None else len(ids)
        if n >= 2 and (best is None or n > best[0]):
            best = (n, name, int(ids.max()))
    if best is None:
        return None
    return f"{best[0]} markers of {_family_name(best[1], best[2])}"


def _layout_error(board: CharucoTarget, corners, ids) -> float:
    """Median distance (in marker sides) of the marker corners from a homography fitted to all
    of them through the board's marker layout."""
    cv_board = board.cv_board()
    where = {int(i): k for k, i in enumerate(np.asarray(cv_board.getIds()).ravel())}
    seen = [
        (where[int(i)], c) for i, c in zip(ids.ravel(), corners, strict=True) if int(i) in where
    ]
    if not seen:
        return 0.0
    marker_obj = cv_board.getObjPoints()
    obj = np.vstack([np.asarray(marker_obj[k])[:, :2] for k, _ in seen]).astype(np.float64)
    img = np.vstack([np.asarray(c).reshape(4, 2) for _, c in seen]).astype(np.float64)
    if len(obj) < 8:
        return 0.0
    H, _ = cv2.findHomography(obj, img, 0)
    if H is None:
        return np.inf
    proj = cv2.perspectiveTransform(obj.reshape(-1, 1, 2), H).reshape(-1, 2)
    side = np.median([np.linalg.norm(c[0, 0] - c[0, 1]) for c in corners])
    return float(np.median(np.linalg.norm(proj - img, axis=1)) / max(side, 1e-9))


def _why_none(gray, board: CharucoTarget, marker_corners, marker_ids) -> str:
    n_markers = 0 if marker_ids is None else len(marker_ids)
    if n_markers == 0:
        other = _other_dictionary(gray, board)
        if other is not None:
            return (
                f"board not found: wrong dictionary? no {board.dictionary} markers, but the "
                f"image shows {other}"
            )
        return f"board not found: no {board.dictionary} markers in the image"
    ids = marker_ids.ravel()
    beyond = ids[ids >= board.n_markers]
    if len(beyond):
        return (
            f"board not found: wrong board size? the image shows {board.dictionary} markers "
            f"with ids up to {int(ids.max())}, but a {board.cols}x{board.rows} board has "
            f"ids 0-{board.n_markers - 1}"
        )
    return (
        f"board not found: only {n_markers} markers and no ChArUco corner between them; the "
        "board is mostly hidden, too small or blurred"
    )


def detect_charuco(image: NDArray[np.uint8], board: CharucoTarget) -> BoardDetection:
    """Find the ChArUco corners of `board` in an image (uint8 (H, W) or (H, W, 3) BGR).

    Returns a `BoardDetection` (ids sorted; image points (N, 2) px, pixel (0, 0) the centre of
    the top-left pixel; board points (N, 3) m), or found=False with the reason: no markers (and
    what the image shows instead), fewer than MIN_CORNERS corners, corners on one line, markers
    not laid out as this board's.
    """
    gray = to_gray(image)
    corners, ids, marker_corners, marker_ids = _detector(board).detectBoard(gray)
    beyond = marker_ids is not None and len(marker_ids) and int(marker_ids.max()) >= board.n_markers
    if beyond:
        return BoardDetection.missing(_why_none(gray, board, marker_corners, marker_ids))
    if marker_ids is not None and len(marker_ids) >= 3:  # noqa: SIM102
        err = _layout_error(board, marker_corners, marker_ids)
        if err > LAYOUT_TOLERANCE:
            return BoardDetection.missing(
                f"board not found: wrong board size? the {len(marker_ids)} markers seen do not "
                f"lie where a {board.cols}x{board.rows} board ({board.n_markers} markers) puts "
                f"them (median error {err:.1f} marker sides); check --cols/--rows"
            )
    if ids is None or len(ids) == 0:
        return BoardDetection.missing(_why_none(gray, board, marker_corners, marker_ids))
    ids = ids.ravel().astype(np.int64)
    if len(ids) < MIN_CORNERS:
        return BoardDetection.missing(
            f"only {len(ids)} ChArUco corners seen; a view needs at least {MIN_CORNERS}"
        )
    if board.cv_board().checkCharucoCornersCollinear(ids.reshape(-1, 1).astype(np.int32)):
        return BoardDetection.missing(
            f"the {len(ids)} ChArUco corners seen lie on one line of the board; they do not fix "
            "its pose"
        )
    order = np.argsort(ids)
    return BoardDetection.of(board, ids[order], corners.reshape(-1, 2)[order])
