"""Colour blobs: ripe-fruit regions by HSV masking, as in seed 002 §2.1 and §3.1.

The image is converted to HSV (OpenCV units: H 0-180, S and V 0-255) and masked with one or
more HSV boxes (`cv2.inRange`); red wraps around H = 0, so the seed's red-chili filter is two
boxes, H 0-11 and 175-180, both with S 42-255 and V 14-151. The mask is opened (removes
speckle) and closed (fills small holes) with elliptical kernels, its outer contours are traced
(`cv2.findContours`), and each contour gives a centre from its moments (`cv2.moments`), an
axis-aligned bounding box (`cv2.boundingRect`, the seed's length and width) and its area.
Contours that fail a check are returned as rejected with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError

HSVBox = tuple[tuple[int, int, int], tuple[int, int, int]]
"""An HSV box ((h_min, s_min, v_min), (h_max, s_max, v_max)) in OpenCV units, inclusive."""

SEED_CHILI_HSV: tuple[HSVBox, ...] = (
    ((0, 42, 14), (11, 255, 151)),
    ((175, 42, 14), (180, 255, 151)),
)
"""Seed 002 §3.1: 351-360 and 0-22 degrees hue, S 0.17-1.00, V 0.05-0.59, in OpenCV units."""


@dataclass(frozen=True)
class Blob:
    """One accepted region: centre (2,) px from the moments, bbox (x, y, w, h) px, area_px
    (contour area), length_px and width_px (the bounding box's height and width, as the seed
    measures a hanging chili)."""

    centre: NDArray[np.float64]
    bbox: tuple[int, int, int, int]
    area_px: float

    @property
    def length_px(self) -> int:
        return self.bbox[3]

    @property
    def width_px(self) -> int:
        return self.bbox[2]


@dataclass(frozen=True)
class RejectedBlob:
    """A contour that was not kept: its centre (2,) px (bbox centre when degenerate), area and
    why."""

    centre: NDArray[np.float64]
    area_px: float
    reason: str


@dataclass(frozen=True)
class BlobDetection:
    """Accepted blobs (largest first), rejected contours, and the cleaned mask (H, W) uint8."""

    blobs: tuple[Blob, ...]
    rejected: tuple[RejectedBlob, ...]
    mask: NDArray[np.uint8]

    @property
    def centres(self) -> NDArray[np.float64]:
        """(N, 2) pixel centres of the accepted blobs."""
        return np.array([b.centre for b in self.blobs]).reshape(-1, 2)


def hsv_mask(
    image_bgr: NDArray[np.uint8],
    boxes: Sequence[HSVBox] = SEED_CHILI_HSV,
    *,
    open_px: int = 3,
    close_px: int = 5,
) -> NDArray[np.uint8]:
    """Binary mask (H, W) uint8 {0, 255} of the pixels inside any HSV box, opened then closed.

    image_bgr: (H, W, 3) uint8 BGR; open_px, close_px: elliptical kernel diameters in pixels
    (0 skips the step).
    """
    img = np.asarray(image_bgr)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise InvalidInputError(
            f"expected a uint8 BGR image of shape (H, W, 3), got {img.dtype} {img.shape}"
        )
    if not boxes:
        raise InvalidInputError("need at least one HSV box")
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    mask: NDArray[np.uint8] = np.zeros(img.shape[:2], np.uint8)
    for lo, hi in boxes:
        mask |= cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))  # type: ignore[arg-type]
    for size, op in ((open_px, cv2.MORPH_OPEN), (close_px, cv2.MORPH_CLOSE)):
        if size > 0:
            kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
            mask = cv2.morphologyEx(mask, op, kernel)  # type: ignore[assignment]
    return mask


def blobs_from_mask(
    mask: NDArray[np.uint8],
    *,
    min_area_px: float = 30.0,
    max_area_px: float | None = None,
    reject_border: bool = False,
) -> BlobDetection:
    """Blobs of the outer contours of a binary mask (H, W) uint8, with the rejected ones.

    Rejected: area below min_area_px ("too small"), above max_area_px ("too large"), and,
    with reject_border, boxes touching the image border ("cut by the image border").
    """
    h, w = mask.shape[:2]
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    kept: list[Blob] = []
    rejected: list[RejectedBlob] = []
    for c in contours:
        x, y, bw, bh = cv2.boundingRect(c)
        m = cv2.moments(c)
        area = float(m["m00"])
        if area > 0:
            centre = np.array([m["m10"] / area, m["m01"] / area])
        else:
            centre = np.array([x + (bw - 1) / 2.0, y + (bh - 1) / 2.0])
        reason = None
        if area < min_area_px:
            reason = f"too small: {area:.0f} px < {min_area_px:.0f} px"
        elif max_area_px is not None and area > max_area_px:
            reason = f"too large: {area:.0f} px > {max_area_px:.0f} px"
        elif reject_border and (x == 0 or y == 0 or x + bw >= w or y + bh >= h):
            reason = "cut by the image border"
        if reason is None:
            kept.append(Blob(centre=centre, bbox=(x, y, bw, bh), area_px=area))
        else:
            rejected.append(RejectedBlob(centre=centre, area_px=area, reason=reason))
    kept.sort(key=lambda b: -b.area_px)
    return BlobDetection(blobs=tuple(kept), rejected=tuple(rejected), mask=mask)


def detect_blobs(
    image_bgr: NDArray[np.uint8],
    boxes: Sequence[HSVBox] = SEED_CHILI_HSV,
    *,
    min_area_px: float = 30.0,
    max_area_px: float | None = None,
    open_px: int = 3,
    close_px: int = 5,
    reject_border: bool = False,
) -> BlobDetection:
    """Fruit blobs in a BGR image (H, W, 3) uint8 (seed 002 §2.1): HSV mask, morphology,
    contours, centres from moments; defaults are the seed's red-chili thresholds."""
    mask = hsv_mask(image_bgr, boxes, open_px=open_px, close_px=close_px)
    return blobs_from_mask(
        mask, min_area_px=min_area_px, max_area_px=max_area_px, reject_border=reject_border
    )
