"""Shared by the calibration commands: read image files and find a checkerboard in each.

`detect_files(paths, detect)` reads every file (an unreadable, truncated or missing file is bad
input: InvalidInputError naming it), checks that all images have one size, and runs a detector
on each with a tqdm progress bar on stderr (shown on a terminal only);
`detect_chessboard_files(paths, board)` does so with the checkerboard detector.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from calbench.errors import InvalidInputError
from calbench.io.images import read_image
from calbench.vision.detect import ChessboardDetection, detect_chessboard
from calbench.vision.targets import Checkerboard

D = TypeVar("D")


@dataclass(frozen=True)
class DetectedImages:
    """Detections of one camera's image files, in the order of `paths`.

    image_size: (width, height) shared by all images; detections: one per path.
    """

    paths: tuple[Path, ...]
    image_size: tuple[int, int]
    detections: tuple[ChessboardDetection, ...]

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.paths]

    @property
    def found(self) -> list[int]:
        """Indices of the images in which the whole board was found."""
        return [i for i, d in enumerate(self.detections) if d.found]

    def corners(self, indices: Sequence[int]) -> list[NDArray[np.float64]]:
        """Corner arrays (N, 2) of the given images (each must have been found)."""
        return [self.detections[i].corners for i in indices]  # type: ignore[misc]

    def not_found(self) -> list[tuple[str, str]]:
        """(file name, reason) of the images in which the board was not found."""
        return [
            (p.name, d.reason or "board not found")
            for p, d in zip(self.paths, self.detections, strict=True)
            if not d.found
        ]


def detect_files(
    paths: Sequence[str | Path],
    detect: Callable[[NDArray[np.uint8]], D],
    *,
    desc: str = "detecting",
) -> tuple[tuple[Path, ...], tuple[int, int], tuple[D, ...]]:
    """Read each image file and run `detect` on it: (paths, (width, height), detections).

    Raises InvalidInputError when there are no files, a file cannot be read, or the images
    differ in size.
    """
    files = tuple(Path(p) for p in paths)
    if not files:
        raise InvalidInputError("no image files given")
    size: tuple[int, int] | None = None
    detections = []
    for path in tqdm(files, desc=desc, unit="image", file=sys.stderr, disable=None, leave=False):
        image = read_image(path)
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif (w, h) != size:
            raise InvalidInputError(
                f"image {path} is {w}x{h} but the first image is {size[0]}x{size[1]}; "
                "all images of one camera must have the same size"
            )
        detections.append(detect(image))
    assert size is not None
    return files, size, tuple(detections)


def detect_chessboard_files(
    paths: Sequence[str | Path], board: Checkerboard, *, desc: str = "detecting"
) -> DetectedImages:
    """Read each image file and detect `board` in it (see `detect_files`)."""
    return DetectedImages(*detect_files(paths, lambda image: detect_chessboard(image, board),
                                        desc=desc))


def require_found(detected: DetectedImages, board: Checkerboard) -> None:
    """InvalidInputError when the board was found in none of the images, with the reason."""
    if not detected.found:
        reasons = {d.reason for d in detected.detections}
        hint = next((r for r in reasons if r and "wrong board size" in r), None)
        raise InvalidInputError(
            f"the {board.cols}x{board.rows} board was not found in any of the "
            f"{len(detected.paths)} images"
            + (f" ({hint.removeprefix('board not found: ')})" if hint else "")
        )
