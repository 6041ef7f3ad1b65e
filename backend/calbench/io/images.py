"""Reading calibration images from files, refusing missing, unreadable and truncated ones.

`cv2.imread` returns None for a file it cannot read and, for a truncated JPEG, a silently
grey-filled partial image; corners found in such an image would be wrong. So the file is read
as bytes, decoded with `cv2.imdecode`, and JPEG and PNG files must end with their end marker
(JPEG EOI `FF D9`, PNG `IEND` chunk).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError

_JPEG_SOI, _JPEG_EOI = b"\xff\xd8", b"\xff\xd9"
_PNG_SIGNATURE, _PNG_IEND = b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"


def _check_complete(path: Path, data: bytes) -> None:
    if data.startswith(_JPEG_SOI) and not data.rstrip(b"\x00\r\n\t ").endswith(_JPEG_EOI):
        raise InvalidInputError(f"image file {path} is truncated (the JPEG end marker is missing)")
    if data.startswith(_PNG_SIGNATURE) and _PNG_IEND not in data[-64:]:
        raise InvalidInputError(f"image file {path} is truncated (the PNG IEND chunk is missing)")


def read_image(path: str | Path) -> NDArray[np.uint8]:
    """Read an image file as uint8 BGR (H, W, 3) (grey files are expanded to three channels).

    Raises InvalidInputError naming the file when it is missing, not a file, empty, not an
    image format OpenCV decodes, or a truncated JPEG/PNG.
    """
    p = Path(path)
    if not p.exists():
        raise InvalidInputError(f"image file {p} does not exist")
    if not p.is_file():
        raise InvalidInputError(f"image path {p} is not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InvalidInputError(f"cannot read image file {p}: {exc.strerror}") from exc
    if not data:
        raise InvalidInputError(f"image file {p} is empty")
    _check_complete(p, data)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None or image.size == 0:
        raise InvalidInputError(f"image file {p} is not an image OpenCV can decode (or is corrupt)")
    return image
