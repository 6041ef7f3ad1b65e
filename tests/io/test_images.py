"""read_image: decodes good files, names the file when it is missing, unreadable or truncated;
pair_files: left and right image files pair up by name."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.io.images import pair_files, pair_key, read_image
from shared_data import SHARED_DATA

REAL_JPEG = SHARED_DATA / "opencv-stereo-chessboard-9x6/left01.jpg"


@pytest.mark.usefixtures("shared_data")
def test_reads_jpeg_and_png_as_bgr(tmp_path: Path) -> None:
    image = read_image(REAL_JPEG)
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    png = tmp_path / "a.png"
    pattern = np.random.default_rng(0).integers(0, 255, (40, 60, 3), dtype=np.uint8)
    cv2.imwrite(str(png), pattern)
    np.testing.assert_array_equal(read_image(png), pattern)


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="nope.png does not exist"):
        read_image(tmp_path / "nope.png")


@pytest.mark.usefixtures("shared_data")
def test_truncated_jpeg_is_refused(tmp_path: Path) -> None:
    data = REAL_JPEG.read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert cv2.imread(str(cut)) is not None  # OpenCV alone would accept it, grey-filled
    with pytest.raises(InvalidInputError, match="cut.jpg is truncated"):
        read_image(cut)


def test_truncated_png_is_refused(tmp_path: Path) -> None:
    png = tmp_path / "full.png"
    cv2.imwrite(str(png), np.random.default_rng(1).integers(0, 255, (80, 80), dtype=np.uint8))
    cut = tmp_path / "cut.png"
    cut.write_bytes(png.read_bytes()[:-40])
    with pytest.raises(InvalidInputError, match="cut.png is truncated"):
        read_image(cut)


def test_empty_and_non_image_files_are_refused(tmp_path: Path) -> None:
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(InvalidInputError, match="empty.png is empty"):
        read_image(empty)
    text = tmp_path / "notes.jpg"
    text.write_text("not an image")
    with pytest.raises(InvalidInputError, match="notes.jpg is not an image"):
        read_image(text)
    with pytest.raises(InvalidInputError, match="is not a file"):
        read_image(tmp_path)


@pytest.mark.parametrize(
    ("left", "right"),
    [
        ("left01.jpg", "right01.jpg"),
        ("stereo/left/img_07.png", "stereo/right/img_07.png"),
        ("L_003.png", "R_003.png"),
        ("cam_l_12.png", "cam_r_12.png"),
        ("Left-5.PNG", "Right-5.PNG"),
    ],
)
def test_left_and_right_names_pair_up(left: str, right: str) -> None:
    assert pair_key(Path(left)) == pair_key(Path(right))
    assert pair_files([Path(left)], [Path(right)]) == [(Path(left), Path(right))]
