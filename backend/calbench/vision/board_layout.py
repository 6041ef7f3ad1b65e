"""What a board looks like on paper: its black rectangles and circles, in the target frame.

`board_layout(board)` gives the ink of any board as shapes in metres, in the frame of
`board.object_points()` (origin at the centre of the features, x to the right, y down the printed
face): filled rectangles (N, 4) as (x0, y0, x1, y1) and filled circles (M, 3) as (x, y, r), and
the white paper (x0, y0, x1, y1) around them with its quiet margin. Printing
(`io.target_print`) and the simulator's board renderer (`hardware.sim.render_boards`) draw the
same shapes, so a rendered view is of the board a technician prints.

Decisions: a checkerboard's and a ChArUco board's top-left square is black (as OpenCV's
`CharucoBoard.generateImage` draws it and as the simulator renders checkerboards); the ChArUco
markers' cells come from `cv2.aruco.generateImageMarker` (one-bit black border); dot boards are
black dots on white. The margin is one square (corner boards) or one spacing (dot boards), at
least 10 mm, which OpenCV's detectors need as a quiet zone.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.vision.targets import (
    Board,
    CharucoTarget,
    Checkerboard,
    CircleGrid,
    DotGrid,
    aruco_dictionary,
)

MIN_MARGIN = 0.01
"""Smallest white margin around the board's ink, metres."""


@dataclass(frozen=True)
class BoardLayout:
    """The ink of a board: rects (N, 4) (x0, y0, x1, y1) and circles (M, 3) (x, y, r), metres
    in the target frame; paper (x0, y0, x1, y1) metres, the white sheet they lie on."""

    rects: NDArray[np.float64]
    circles: NDArray[np.float64]
    paper: tuple[float, float, float, float]

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the paper, metres."""
        x0, y0, x1, y1 = self.paper
        return (x1 - x0, y1 - y0)


def _squares(cols: int, rows: int, side: float, black_first: bool) -> list[list[float]]:
    """Black squares of a cols x rows chequer of `side`, centred, the top-left one black when
    black_first."""
    x0, y0 = -cols * side / 2.0, -rows * side / 2.0
    return [
        [x0 + c * side, y0 + r * side, x0 + (c + 1) * side, y0 + (r + 1) * side]
        for r in range(rows)
        for c in range(cols)
        if ((r + c) % 2 == 0) == black_first
    ]


def _charuco_markers(board: CharucoTarget) -> list[list[float]]:
    """The black cells of every marker of a ChArUco board, as rectangles."""
    dictionary = aruco_dictionary(board.dictionary)
    bits = int(dictionary.markerSize) + 2
    cv_board = board.cv_board()
    cx, cy = board.cols * board.square / 2.0, board.rows * board.square / 2.0
    cell = board.marker / bits
    rects = []
    for marker_id, corners in zip(
        np.ravel(cv_board.getIds()), cv_board.getObjPoints(), strict=True
    ):
        img = cv2.aruco.generateImageMarker(dictionary, int(marker_id), bits, borderBits=1)
        mx, my = float(corners[0][0]) - cx, float(corners[0][1]) - cy  # top-left corner
        for r, c in zip(*np.nonzero(img < 128), strict=True):
            rects.append([mx + c * cell, my + r * cell, mx + (c + 1) * cell, my + (r + 1) * cell])
    return rects


def board_layout(board: Board) -> BoardLayout:
    """The shapes of `board` in its target frame (module docstring), metres."""
    circles = np.zeros((0, 3))
    if isinstance(board, Checkerboard):
        rects = _squares(board.cols + 1, board.rows + 1, board.square, True)
        half = ((board.cols + 1) * board.square / 2.0, (board.rows + 1) * board.square / 2.0)
        margin = board.square
    elif isinstance(board, CharucoTarget):
        rects = _squares(board.cols, board.rows, board.square, True) + _charuco_markers(board)
        half = (board.cols * board.square / 2.0, board.rows * board.square / 2.0)
        margin = board.square
    else:
        rects = []
        pts = board.object_points()
        r = board.radius if isinstance(board, CircleGrid) else board.dot_radius
        circles = np.column_stack([pts[:, :2], np.full(len(pts), r)])
        pitch = board.spacing if isinstance(board, CircleGrid) else board.pitch
        half = (float(np.abs(pts[:, 0]).max()) + r, float(np.abs(pts[:, 1]).max()) + r)
        margin = pitch if isinstance(board, CircleGrid | DotGrid) else MIN_MARGIN
    m = max(margin, MIN_MARGIN)
    paper = (-half[0] - m, -half[1] - m, half[0] + m, half[1] + m)
    return BoardLayout(np.asarray(rects, np.float64).reshape(-1, 4), circles, paper)


def rasterise_layout(
    layout: BoardLayout, texels_per_m: float, *, paper: float = 255.0, ink: float = 0.0
) -> NDArray[np.float32]:
    """The layout drawn as a grey texture (H, W) float32 with anti-aliased edges, paper level
    `paper` and ink `ink`; texel (i, j) covers target-frame x = paper_x0 + (j + 0.5) / s,
    y = paper_y0 + (i + 0.5) / s with s = texels_per_m (texel centres)."""
    x0, y0, x1, y1 = layout.paper
    w, h = int(np.ceil((x1 - x0) * texels_per_m)), int(np.ceil((y1 - y0) * texels_per_m))
    cover = np.zeros((h, w), np.float32)  # ink coverage of each texel, 0..1
    for rx0, ry0, rx1, ry1 in layout.rects:
        # exact area coverage: the outer product of the rectangle's 1-D coverage of the texel
        # columns and rows (texel j spans [j, j + 1) texels from the paper's edge)
        u0, u1 = (rx0 - x0) * texels_per_m, (rx1 - x0) * texels_per_m
        v0, v1 = (ry0 - y0) * texels_per_m, (ry1 - y0) * texels_per_m
        j = np.arange(max(int(np.floor(u0)), 0), min(int(np.ceil(u1)), w))
        i = np.arange(max(int(np.floor(v0)), 0), min(int(np.ceil(v1)), h))
        if len(i) == 0 or len(j) == 0:
            continue
        cu = np.clip(np.minimum(u1, j + 1) - np.maximum(u0, j), 0, 1)
        cv = np.clip(np.minimum(v1, i + 1) - np.maximum(v0, i), 0, 1)
        cover[i[0] : i[-1] + 1, j[0] : j[-1] + 1] += np.outer(cv, cu).astype(np.float32)
    img = np.full((h, w), 255, np.uint8)
    shift = 4
    scale = texels_per_m * (1 << shift)
    for x, y, rad in layout.circles:
        # OpenCV's pixel j is centred at j; texel j's centre is j + 0.5 texels from the edge
        centre = (int(round(((x - x0) * texels_per_m - 0.5) * (1 << shift))),
                  int(round(((y - y0) * texels_per_m - 0.5) * (1 << shift))))  # fmt: skip
        cv2.circle(img, centre, int(round(rad * scale)), 0, -1, cv2.LINE_AA, shift)
    cover = np.maximum(np.minimum(cover, 1.0), 1.0 - img.astype(np.float32) / 255.0)
    return (paper + (ink - paper) * cover).astype(np.float32)
