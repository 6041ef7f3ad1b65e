"""Fruit blobs: the seed 002 HSV thresholds find ripe red chilies and nothing else."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.vision.detect import SEED_CHILI_HSV, detect_blobs, hsv_mask

GREEN_BG = (40, 120, 45)  # leaves: H ~ 60
RIPE = (20, 25, 140)  # dark red: H ~ 2, S ~ 219, V 140 (the seed's V <= 151)
RIPE_MAGENTA_SIDE = (25, 10, 130)  # H ~ 176, the second hue band
UNRIPE = (30, 150, 60)
BRIGHT_RED = (0, 0, 255)  # V 255: outside the seed's V range


def _scene() -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
    img = np.full((240, 320, 3), GREEN_BG, np.uint8)
    chilies = [(60.3, 80.7, 8.0, 30.0), (150.6, 120.2, 7.0, 26.0), (250.1, 60.9, 9.0, 34.0)]
    for k, (x, y, a, b) in enumerate(chilies):
        colour = RIPE if k != 1 else RIPE_MAGENTA_SIDE
        s = 16  # 4 bits of sub-pixel precision
        cv2.ellipse(
            img,
            (round(x * s), round(y * s)),
            (round(a * s), round(b * s)),
            0,
            0,
            360,
            colour,
            -1,
            cv2.LINE_AA,
            shift=4,
        )
    cv2.ellipse(img, (200, 190), (8, 30), 0, 0, 360, UNRIPE, -1)
    cv2.circle(img, (290, 200), 12, BRIGHT_RED, -1)
    cv2.rectangle(img, (20, 200), (27, 207), RIPE, -1)  # an 8x8 px speck
    return img, chilies


def test_seed_thresholds_find_only_ripe_chilies_with_subpixel_centres() -> None:
    img, chilies = _scene()
    det = detect_blobs(img, min_area_px=100)
    assert len(det.blobs) == 3
    found = sorted(det.blobs, key=lambda b: b.centre[0])
    for blob, (x, y, a, b) in zip(found, chilies, strict=True):
        assert np.allclose(blob.centre, [x, y], atol=0.15)
        assert abs(blob.width_px - (2 * a + 1)) <= 2 and abs(blob.length_px - (2 * b + 1)) <= 2
        assert blob.area_px == pytest.approx(np.pi * a * b, rel=0.1)
    assert len(det.rejected) == 1 and det.rejected[0].reason.startswith("too small")
    assert np.allclose(det.rejected[0].centre, [23.5, 203.5], atol=0.5)


def test_mask_excludes_unripe_fruit_and_overexposed_red() -> None:
    img, _ = _scene()
    mask = hsv_mask(img, SEED_CHILI_HSV)
    assert mask[190, 200] == 0  # unripe
    assert mask[200, 290] == 0  # V 255 is above the seed's 151
    assert mask[81, 60] == 255 and mask[120, 150] == 255


def test_non_bgr_input_is_refused() -> None:
    with pytest.raises(InvalidInputError, match=r"uint8 BGR"):
        detect_blobs(np.zeros((10, 10), np.uint8))
