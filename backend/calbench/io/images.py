"""Calibration images and files: reading (refusing missing, unreadable and truncated files),
reading a camera's set lazily, and writing.

`cv2.imread` returns None for a file it cannot read and, for a truncated JPEG, a silently
grey-filled partial image; corners found in such an image would be wrong. So the file is read
as bytes, decoded with `cv2.imdecode`, and JPEG and PNG files must end with their end marker
(JPEG EOI `FF D9`, PNG `IEND` chunk). `read_images` reads a camera's files one at a time as
a detector consumes them (`calbench.vision.detect.detect_images`), with a progress bar on a
terminal; `write_image` encodes by the file's suffix and writes atomically. `pair_files` pairs
a stereo rig's left and right files by name: names that match once "left"/"right" (or a
leading "l"/"r" token) are removed, e.g. left01.jpg <-> right01.jpg or left/img_07.png <->
right/img_07.png.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from calbench.errors import InvalidInputError
from calbench.io._document import write_bytes_atomic

_SIDE = re.compile(r"left|right|(?:^|(?<=[_\-. ]))[lr](?=[_\-. \d])", re.IGNORECASE)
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


def read_images(
    paths: Sequence[str | Path], *, desc: str = "reading"
) -> Iterator[NDArray[np.uint8]]:
    """The images (H, W, 3) uint8 BGR of `paths`, read one at a time as they are consumed (see
    `read_image`), with a tqdm bar named `desc` on stderr (on a terminal only).

    Raises InvalidInputError at once when `paths` is empty.
    """
    files = [Path(p) for p in paths]
    if not files:
        raise InvalidInputError("no image files given")
    bar = tqdm(files, desc=desc, unit="image", file=sys.stderr, disable=None, leave=False)
    return (read_image(p) for p in bar)


def write_image(path: str | Path, image: NDArray[np.uint8]) -> None:
    """Encode an image (H, W[, 3]) uint8 BGR in the format of the path's suffix (.png, .jpg)
    and write it atomically, making missing parent directories; InvalidInputError when OpenCV
    cannot encode it."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ok, data = cv2.imencode(p.suffix, image)
    if not ok:
        raise InvalidInputError(f"could not encode image {p}")
    write_bytes_atomic(p, data.tobytes())


def pair_key(path: str | Path) -> str:
    """The name a left and a right image share: the file name without its side marker."""
    return _SIDE.sub("", Path(path).name.lower(), count=1)


def pair_files(left: Sequence[Path], right: Sequence[Path]) -> list[tuple[Path, Path]]:
    """Left/right pairs by matching names (`pair_key`), in the order of `left`;
    InvalidInputError when the sets do not pair up."""
    if not left or not right:
        raise InvalidInputError("give the images of both cameras: --left L... --right R...")
    if len(left) != len(right):
        raise InvalidInputError(
            f"{len(left)} left images but {len(right)} right images: the sets must pair up"
        )
    by_key = {pair_key(p): p for p in right}
    pairs = []
    for p in left:
        q = by_key.get(pair_key(p))
        if q is None:
            raise InvalidInputError(
                f"left image {p.name} has no right partner (expected a name like "
                f"{p.name.replace('left', 'right')} among the right images)"
            )
        pairs.append((p, q))
    if len({q for _, q in pairs}) != len(pairs):
        raise InvalidInputError("several left images match the same right image name")
    return pairs


def decode_image(data: bytes, name: str) -> NDArray[np.uint8]:
    """Decode an encoded image (PNG, JPEG, ...) held in memory, an upload or a stored blob, as
    uint8 BGR (H, W, 3); InvalidInputError naming `name` when it is empty, truncated or not an
    image OpenCV decodes."""
    if not data:
        raise InvalidInputError(f"image {name} is empty")
    _check_complete(Path(name), data)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None or image.size == 0:
        raise InvalidInputError(f"image {name} is not an image OpenCV can decode (or is corrupt)")
    return image


def encode_png(image: NDArray[np.uint8]) -> bytes:
    """The PNG bytes of a uint8 image (lossless: a stored capture is the frame as captured)."""
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise InvalidInputError("could not encode the image as PNG")
    return data.tobytes()
