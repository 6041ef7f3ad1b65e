"""A detector run over one camera's images, as arrays: the shared size check and the results.

`detect_images(images, detect)` runs any detector on each uint8 BGR image (H, W, 3) of one
camera, checking that all have one size; `detect_chessboard_images(images, board)` does so with
the checkerboard detector and keeps the detections with the images' names (`DetectedImages`);
`require_found` refuses a set in which the board was found nowhere. The images may be a lazy
iterable (a file reader's generator), so that a large set is never held in memory at once;
reading files is `calbench.io.images`'s.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.vision.detect.chessboard import ChessboardDetection, detect_chessboard
from calbench.vision.targets import Checkerboard

D = TypeVar("D")


@dataclass(frozen=True)
class DetectedImages:
    """Checkerboard detections of one camera's images, in the order given.

    names: one per image (file names, or "image N"); image_size: (width, height) px shared by
    all images; detections: one per image.
    """

    names: tuple[str, ...]
    image_size: tuple[int, int]
    detections: tuple[ChessboardDetection, ...]

    @property
    def found(self) -> list[int]:
        """Indices of the images in which the whole board was found."""
        return [i for i, d in enumerate(self.detections) if d.found]

    def corners(self, indices: Sequence[int]) -> list[NDArray[np.float64]]:
        """Corner arrays (N, 2) px of the given images (each must have been found)."""
        return [self.detections[i].corners for i in indices]  # type: ignore[misc]

    def not_found(self) -> list[tuple[str, str]]:
        """(image name, reason) of the images in which the board was not found."""
        return [
            (name, d.reason or "board not found")
            for name, d in zip(self.names, self.detections, strict=True)
            if not d.found
        ]


def image_names(names: Sequence[str] | None, n: int) -> tuple[str, ...]:
    """`names` as a tuple, or "image 0".."image n-1" when None."""
    return tuple(names) if names is not None else tuple(f"image {i}" for i in range(n))


def detect_images(
    images: Iterable[NDArray[np.uint8]],
    detect: Callable[[NDArray[np.uint8]], D],
    *,
    names: Sequence[str] | None = None,
) -> tuple[tuple[int, int], tuple[D, ...]]:
    """Run `detect` on each image (H, W, 3) uint8 BGR of one camera: ((width, height), detections).

    names: one per image, used in the messages (default "image N"). Raises InvalidInputError
    when there are no images or they differ in size.
    """
    size: tuple[int, int] | None = None
    detections = []
    for i, image in enumerate(images):
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif (w, h) != size:
            name = names[i] if names is not None else f"image {i}"
            raise InvalidInputError(
                f"image {name} is {w}x{h} but the first image is {size[0]}x{size[1]}; "
                "all images of one camera must have the same size"
            )
        detections.append(detect(image))
    if size is None:
        raise InvalidInputError("no images given")
    return size, tuple(detections)


def detect_chessboard_images(
    images: Iterable[NDArray[np.uint8]],
    board: Checkerboard,
    *,
    names: Sequence[str] | None = None,
) -> DetectedImages:
    """Detect `board` in each image (see `detect_images`); names default to "image N"."""
    size, detections = detect_images(
        images, lambda image: detect_chessboard(image, board), names=names
    )
    return DetectedImages(image_names(names, len(detections)), size, detections)


def require_found(detected: DetectedImages, board: Checkerboard) -> None:
    """InvalidInputError when the board was found in none of the images, with the reason."""
    if not detected.found:
        reasons = {d.reason for d in detected.detections}
        hint = next((r for r in reasons if r and "wrong board size" in r), None)
        raise InvalidInputError(
            f"the {board.cols}x{board.rows} board was not found in any of the "
            f"{len(detected.names)} images"
            + (f" ({hint.removeprefix('board not found: ')})" if hint else "")
        )
