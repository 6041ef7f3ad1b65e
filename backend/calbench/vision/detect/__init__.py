"""Target detectors: pixel features in the order of their target's `object_points()`: checkerboard
corners, the dot grid's dots, and colour blobs (fruit); a detector run over one camera's images.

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
from calbench.vision.detect.images import (
    DetectedImages,
    detect_chessboard_images,
    detect_images,
    image_names,
    require_found,
)

__all__ = [
    "Blob",
    "BlobDetection",
    "COARSE_SIDE_PX",
    "ChessboardDetection",
    "DetectedImages",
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
    "detect_chessboard_images",
    "detect_dotgrid",
    "detect_images",
    "dot_mask",
    "extends_beyond",
    "hsv_mask",
    "image_names",
    "refine_corners",
    "require_found",
    "to_gray",
]
