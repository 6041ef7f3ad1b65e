"""Target detectors: pixel features in the order of their target's `object_points()`: checkerboard
corners, the dot grid's dots, and colour blobs (fruit).

Callers import from the package (`calbench.vision.detect.NAME`), never a submodule.
"""

from __future__ import annotations

from calbench.vision.detect.blobs import (
    SEED_CHILI_HSV,
    Blob,
    BlobDetection,
    RejectedBlob,
    blobs_from_mask,
    detect_blobs,
    hsv_mask,
)
from calbench.vision.detect.chessboard import (
    COARSE_SIDE_PX,
    MIN_COARSE_SPACING_PX,
    ChessboardDetection,
    canonical_order,
    detect_chessboard,
    extends_beyond,
    refine_corners,
)
from calbench.vision.detect.dotgrid import (
    MATCH_RADIUS,
    DotGridDetection,
    RejectedDot,
    common_dots,
    detect_dotgrid,
    dot_mask,
)
from calbench.vision.detect.gray import (
    to_gray,
)

__all__ = [
    "Blob",
    "BlobDetection",
    "COARSE_SIDE_PX",
    "ChessboardDetection",
    "DotGridDetection",
    "MATCH_RADIUS",
    "MIN_COARSE_SPACING_PX",
    "RejectedBlob",
    "RejectedDot",
    "SEED_CHILI_HSV",
    "blobs_from_mask",
    "canonical_order",
    "common_dots",
    "detect_blobs",
    "detect_chessboard",
    "detect_dotgrid",
    "dot_mask",
    "extends_beyond",
    "hsv_mask",
    "refine_corners",
    "to_gray",
]
