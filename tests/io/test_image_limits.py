"""Image limits (issue 15): an image is refused by its header, before decoding, when it claims
more pixels than the limit (a decompression bomb is never decoded); empty, truncated,
unreadable files and directories are refused naming the file; the server's decode path and the
command line's file path share the one check."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest

from bad_input import png_bomb
from calbench.errors import InvalidInputError
from calbench.io import images
from calbench.io.images import MAX_IMAGE_PIXELS, decode_image, header_size, read_image


def _jpeg(width: int = 64, height: int = 48) -> bytes:
    ok, data = cv2.imencode(".jpg", np.zeros((height, width, 3), np.uint8))
    assert ok
    return data.tobytes()


def _jpeg_claiming(width: int, height: int) -> bytes:
    """A small JPEG whose SOF0 segment is rewritten to claim width x height."""
    data = bytearray(_jpeg())
    i = data.index(b"\xff\xc0")
    data[i + 5:i + 9] = struct.pack(">HH", height, width)
    return bytes(data)


@pytest.fixture
def no_decoding(monkeypatch: pytest.MonkeyPatch) -> None:
    """cv2.imdecode must not be reached: the header alone refuses the image."""
    def refuse(*args: object) -> None:
        raise AssertionError("cv2.imdecode called on an image the header should refuse")
    monkeypatch.setattr(images.cv2, "imdecode", refuse)


@pytest.mark.usefixtures("no_decoding")
def test_png_bomb_is_refused_by_its_header_naming_size_and_limit(tmp_path: Path) -> None:
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_bomb())
    assert bomb.stat().st_size < 200
    with pytest.raises(InvalidInputError) as err:
        read_image(bomb)
    message = str(err.value)
    assert "bomb.png" in message and "60000x60000" in message and "50 megapixels" in message


@pytest.mark.usefixtures("no_decoding")
def test_png_bomb_upload_is_refused_before_decoding() -> None:
    with pytest.raises(InvalidInputError, match=r"left\.png is 60000x60000"):
        decode_image(png_bomb(), "left.png")


@pytest.mark.usefixtures("no_decoding")
def test_jpeg_claiming_a_huge_frame_is_refused_by_its_sof() -> None:
    with pytest.raises(InvalidInputError, match="65000x65000"):
        decode_image(_jpeg_claiming(65000, 65000), "big.jpg")


@pytest.mark.usefixtures("no_decoding")
def test_the_limit_is_the_callers(tmp_path: Path) -> None:
    """The server passes Settings.max_image_pixels: a smaller limit refuses a smaller image."""
    data = _jpeg(64, 48)
    with pytest.raises(InvalidInputError, match="limit of 0.001 megapixels"):
        decode_image(data, "small.jpg", max_pixels=1000)


def test_images_within_the_limit_decode_as_before() -> None:
    assert decode_image(_jpeg(64, 48), "ok.jpg").shape == (48, 64, 3)
    assert header_size(_jpeg(64, 48)) == (64, 48)
    assert header_size(png_bomb(7, 5)) == (7, 5)
    assert MAX_IMAGE_PIXELS == 50_000_000
    # exactly at the limit passes
    assert decode_image(_jpeg(64, 48), "ok.jpg", max_pixels=64 * 48).shape == (48, 64, 3)


def test_a_format_without_a_header_check_is_limited_once_decoded() -> None:
    ok, tiff = cv2.imencode(".tiff", np.zeros((40, 50, 3), np.uint8))
    assert ok and header_size(tiff.tobytes()) is None
    with pytest.raises(InvalidInputError, match="50x40"):
        decode_image(tiff.tobytes(), "t.tiff", max_pixels=1000)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty.png is empty"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "is truncated"),
        (b"\xff\xd8\xff\xe0\x00\x10JFIF", "is truncated"),
        (b"not an image at all", "not an image OpenCV can decode"),
        (b"\xff\xd8\xff\xc0\x00\x11\x08" + b"\xff" * 20 + b"\xff\xd9", "empty.png"),
    ],
)
def test_empty_truncated_and_garbage_files_are_named(
    tmp_path: Path, content: bytes, message: str
) -> None:
    path = tmp_path / "empty.png"
    path.write_bytes(content)
    with pytest.raises(InvalidInputError, match=message) as err:
        read_image(path)
    assert "empty.png" in str(err.value)


def test_a_directory_is_named(tmp_path: Path) -> None:
    (tmp_path / "shots.png").mkdir()
    with pytest.raises(InvalidInputError, match="shots.png is not a file"):
        read_image(tmp_path / "shots.png")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_an_unreadable_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "locked.jpg"
    path.write_bytes(_jpeg())
    path.chmod(0)
    with pytest.raises(InvalidInputError, match="cannot read image file .*locked.jpg"):
        read_image(path)


@pytest.mark.usefixtures("no_decoding")
def test_upload_of_a_bomb_and_of_a_truncated_image_name_the_upload() -> None:
    with pytest.raises(InvalidInputError, match="up.png is truncated"):
        decode_image(png_bomb()[:-12], "up.png")
    with pytest.raises(InvalidInputError, match="up.png is empty"):
        decode_image(b"", "up.png")
