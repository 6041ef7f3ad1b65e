"""One detection for every board: ids, image points and board points, whatever the board.

`detect_board(image, board)` runs the board's own detector (checkerboard, dot grid, ChArUco,
circle grid) and returns a `BoardDetection`: the ids of the features seen (indices into
`board.object_points()`), their pixels and their target-frame points, or found=False with the
reason. The solvers take (board points, image points) per view and never learn which board it
was; a stereo pair is matched by id (`vision.stereo.common_points`), so each camera may see a
different part of a ChArUco board. `detect_board_images` runs it over one camera's images.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.vision.detect.charuco import detect_charuco
from calbench.vision.detect.chessboard import detect_chessboard
from calbench.vision.detect.circlegrid import detect_circlegrid
from calbench.vision.detect.detection import BoardDetection
from calbench.vision.detect.dotgrid import detect_dotgrid
from calbench.vision.detect.images import detect_images, image_names
from calbench.vision.targets import Board, CharucoTarget, Checkerboard, CircleGrid, board_name


def detect_board(image: NDArray[np.uint8], board: Board) -> BoardDetection:
    """Detect `board` in an image (uint8 (H, W) grey or (H, W, 3) BGR); never raises for an
    image without the board (found=False and the reason instead)."""
    if isinstance(board, CharucoTarget):
        return detect_charuco(image, board)
    if isinstance(board, CircleGrid):
        return detect_circlegrid(image, board)
    if isinstance(board, Checkerboard):
        cb = detect_chessboard(image, board)
        if not cb.found or cb.corners is None:
            return BoardDetection.missing(cb.reason or "board not found")
        return BoardDetection.of(board, np.arange(board.n_points), cb.corners)
    dg = detect_dotgrid(image, board)
    if not dg.found:
        return BoardDetection.missing(dg.reason or "board not found")
    return BoardDetection.of(board, dg.indices, dg.points)


@dataclass(frozen=True)
class BoardImages:
    """Detections of one board in one camera's images: names, image_size (width, height) px,
    and one BoardDetection per image, in the order given."""

    names: tuple[str, ...]
    image_size: tuple[int, int]
    detections: tuple[BoardDetection, ...]

    @property
    def found(self) -> list[int]:
        """Indices of the images in which the board was found."""
        return [i for i, d in enumerate(self.detections) if d.found]

    def not_found(self) -> list[tuple[str, str]]:
        """(image name, reason) of the images in which the board was not found."""
        return [
            (n, d.reason or "board not found")
            for n, d in zip(self.names, self.detections, strict=True)
            if not d.found
        ]


def detect_board_images(
    images: Iterable[NDArray[np.uint8]], board: Board, *, names: Sequence[str] | None = None
) -> BoardImages:
    """`detect_board` on each image (H, W, 3) uint8 of one camera (see `detect_images`)."""
    size, dets = detect_images(images, lambda image: detect_board(image, board), names=names)
    return BoardImages(image_names(names, len(dets)), size, dets)


def require_board_found(detected: BoardImages, board: Board) -> None:
    """InvalidInputError when the board was found in none of the images, with what was seen."""
    if detected.found:
        return
    reasons = [d.reason for d in detected.detections if d.reason]
    hint = next((r for r in reasons if r != "board not found"), None)
    raise InvalidInputError(
        f"the {board_name(board)} {board.cols}x{board.rows} board was not found in any of the "
        f"{len(detected.names)} images"
        + (f" ({hint.removeprefix('board not found: ')})" if hint else "")
    )
