"""Grey conversion shared by the detectors (and the depth maps): one `to_gray` for every
image layout calbench accepts."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError


def to_gray(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """A uint8 image (H, W), (H, W, 1), (H, W, 3) BGR or (H, W, 4) BGRA as (H, W) grey."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise InvalidInputError(f"image must be uint8, got {img.dtype}")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] in (1, 3, 4):
        if img.shape[2] == 1:
            return img[:, :, 0]
        code = cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        return cv2.cvtColor(img, code)  # type: ignore[return-value]
    raise InvalidInputError(f"image must be (H, W) or (H, W, 3), got shape {img.shape}")
