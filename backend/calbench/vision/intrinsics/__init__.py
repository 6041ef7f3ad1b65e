"""Camera intrinsics (seed 000 Eq. 2-9): Zhang's closed form from homographies, the
Schur-complement bundle with lens distortion and model selection, and the dot-centroid bias
correction for dot targets.

Callers import from the package (`calbench.vision.intrinsics.NAME`), never a submodule.
"""

from __future__ import annotations

from calbench.vision.intrinsics.bundle import (
    BundleState,
    intrinsic_vector,
    levenberg_marquardt,
    reprojection_residuals,
)
from calbench.vision.intrinsics.calibrate import (
    AUTO_LADDER,
    AUTO_PENALTY,
    DIST_NAMES,
    DISTORTION_MODELS,
    MIN_VIEWS,
    IntrinsicsResult,
    calibrate_intrinsics,
    cramer_rao_covariance,
    intrinsic_information,
)
from calbench.vision.intrinsics.dot_bias import (
    centroid_offsets,
    corrected_centroids,
    pinhole_centroid_offsets,
)
from calbench.vision.intrinsics.next_view import (
    ViewHint,
    candidate_poses,
    next_best_view,
    projection_std,
)
from calbench.vision.intrinsics.zhang import (
    homography_dlt,
    initial_estimate,
    pose_from_homography,
    zhang_closed_form,
)

__all__ = [
    "AUTO_LADDER",
    "AUTO_PENALTY",
    "BundleState",
    "DISTORTION_MODELS",
    "DIST_NAMES",
    "IntrinsicsResult",
    "MIN_VIEWS",
    "ViewHint",
    "calibrate_intrinsics",
    "candidate_poses",
    "centroid_offsets",
    "corrected_centroids",
    "cramer_rao_covariance",
    "homography_dlt",
    "initial_estimate",
    "intrinsic_information",
    "intrinsic_vector",
    "levenberg_marquardt",
    "next_best_view",
    "pinhole_centroid_offsets",
    "pose_from_homography",
    "projection_std",
    "reprojection_residuals",
    "zhang_closed_form",
]
