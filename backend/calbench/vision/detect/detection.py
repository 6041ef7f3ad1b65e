"""The one kind of detection every board detector returns (`BoardDetection`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.vision.targets import Board


@dataclass(frozen=True)
class BoardDetection:
    """found: the board was located; ids (N,) int64 indices into `board.object_points()`,
    image_points (N, 2) px (pixel (0, 0) the centre of the top-left pixel), object_points
    (N, 3) metres in the target frame, row i of each the same feature; reason: why not found
    (None when found)."""

    found: bool
    ids: NDArray[np.int64]
    image_points: NDArray[np.float64]
    object_points: NDArray[np.float64]
    reason: str | None = None

    @staticmethod
    def missing(reason: str) -> BoardDetection:
        """A detection that found nothing, with the reason."""
        return BoardDetection(
            False, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 3)), reason
        )

    @staticmethod
    def of(board: Board, ids: ArrayLike, image_points: ArrayLike) -> BoardDetection:
        """A found detection of `board`'s features `ids` at `image_points` (N, 2) px."""
        k = np.asarray(ids, np.int64).reshape(-1)
        return BoardDetection(
            True,
            k,
            np.asarray(image_points, np.float64).reshape(-1, 2),
            board.object_points()[k],
        )

    def points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """(object points (N, 3) m, image points (N, 2) px), or None when not found."""
        return (self.object_points, self.image_points) if self.found else None
