"""Target detectors: pixel features in the order of their target's `object_points()`: checkerboard
corners, the dot grid's dots, ChArUco corners, circle grids, and colour blobs (fruit); a detector
run over one camera's images. `detect_board` detects any board and returns the one kind of
detection (`BoardDetection`: ids, image points, board points) that the solvers take.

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
from calbench.vision.detect.board import (
    BoardImages,
    detect_board,
    detect_board_images,
    require_board_found,
)
from calbench.vision.detect.charuco import (
    MIN_CORNERS,
    detect_charuco,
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
from calbench.vision.detect.circlegrid import (
    detect_circlegrid,
)
from calbench.vision.detect.detection import (
    BoardDetection,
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
from calbench.vision.detect.opencv_reference import (
    opencv_calibrate,
    opencv_detect,
)

__all__ = [
    "Blob",
    "BlobDetection",
    "BoardDetection",
    "BoardImages",
    "COARSE_SIDE_PX",
    "ChessboardDetection",
    "DetectedImages",
    "DotGridDetection",
    "MATCH_RADIUS",
    "MIN_COARSE_SPACING_PX",
    "MIN_CORNERS",
    "RejectedBlob",
    "RejectedDot",
    "SEED_CHILI_HSV",
    "blobs_from_mask",
    "canonical_order",
    "common_dots",
    "detect_blobs",
    "detect_board",
    "detect_board_images",
    "detect_charuco",
    "detect_chessboard",
    "detect_chessboard_images",
    "detect_circlegrid",
    "detect_dotgrid",
    "detect_images",
    "dot_mask",
    "extends_beyond",
    "hsv_mask",
    "image_names",
    "opencv_calibrate",
    "opencv_detect",
    "refine_corners",
    "require_board_found",
    "require_found",
    "to_gray",
]
