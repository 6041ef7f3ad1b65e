"""A stereo rig from image pairs of a target: each camera's intrinsics, then the rig.

What the `calibrate stereo` command and the server's rig step share, on arrays (no files):
detect the checkerboard or dot grid in every image (`calibrate_rig`), calibrate each camera's
intrinsics from all of its images in which the target was found (`calibrate_camera_views`),
match the views found in both images (`stereo_views`) and calibrate the rig from them
(`calibrate_stereo`), by default refining both cameras' intrinsics with it so that the rig's
std account for their uncertainty.

A dot's detected centre is the centroid of its image, which perspective and distortion move off
the image of its centre; for a dot grid each camera's centroids are corrected by
`vision.intrinsics.corrected_centroids` at the poses of a first calibration, which is then
repeated (DOT_ROUNDS), and the rig is calibrated from the corrected centroids.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.vision.detect import detect_images
from calbench.vision.intrinsics import IntrinsicsResult, calibrate_intrinsics, corrected_centroids
from calbench.vision.stereo.calibrate import StereoResult, board_pose, calibrate_stereo
from calbench.vision.stereo.pairs import (
    TargetPoints,
    board_symmetries,
    stereo_views,
    target_points,
)
from calbench.vision.targets import Board, board_name, dot_radius

MIN_PAIRS = 3
"""Fewest images of each camera, and fewest pairs with the target found in both, that a rig is
calibrated from."""

DOT_ROUNDS = 2
"""Dot-centroid corrections, each followed by a new intrinsics calibration (the offsets depend
only weakly on the pose, so a second round changes them by far less than the noise)."""


@dataclass(frozen=True)
class CameraCalibration:
    """One camera calibrated from its own views of the target.

    result: the intrinsics (its views are the images `found`, in that order); found: indices
    of the images in which the target was found; detections: per image (object points (N, 3)
    m, pixels (N, 2)) or None, the pixels of a dot grid corrected at the calibrated poses.
    """

    result: IntrinsicsResult
    found: tuple[int, ...]
    detections: tuple[TargetPoints | None, ...]


@dataclass(frozen=True)
class RigCalibration:
    """Both cameras' own calibrations and the rig calibrated from their common views.

    pairs: the image pair each view of `stereo` comes from (`stereo.used` and
    `stereo.rejected` index these views).
    """

    left: CameraCalibration
    right: CameraCalibration
    stereo: StereoResult
    pairs: tuple[int, ...]


def target_name(target: Board) -> str:
    """The board's `--board` name ("chessboard", "dotgrid", "charuco", ...), as the command
    line names the target in its messages."""
    return board_name(target)


def _calibrate(
    detections: Sequence[TargetPoints | None],
    found: Sequence[int],
    size: tuple[int, int],
    distortion: str = "auto",
) -> IntrinsicsResult:
    views = [d for d in (detections[i] for i in found) if d is not None]
    return calibrate_intrinsics(
        [v[0] for v in views], [v[1] for v in views], size, distortion=distortion
    )


def calibrate_camera_views(
    detections: Sequence[TargetPoints | None],
    image_size: tuple[int, int],
    *,
    dot_radius: float = 0.0,
    distortion: str = "auto",
) -> CameraCalibration:
    """Intrinsics from every image in which the target was found (detections: per image
    (object points (N, 3) m, pixels (N, 2)) or None; image_size (width, height) px). With
    dot_radius > 0 (m, a dot board) the centroids are corrected at the previous round's poses
    and the camera recalibrated, DOT_ROUNDS times. distortion: as `calibrate_intrinsics`."""
    raw = list(detections)
    found = [i for i, d in enumerate(raw) if d is not None]
    dets = list(raw)
    result = _calibrate(dets, found, image_size, distortion)
    for _ in range(DOT_ROUNDS if dot_radius > 0 else 0):
        dets = list(raw)
        for j, i in enumerate(found):
            obj, uv = raw[i]  # type: ignore[misc]
            T_c_g = (
                result.T_c_g[result.used.index(j)]
                if j in result.used
                else board_pose(result.camera, obj, uv)
            )
            dets[i] = (obj, corrected_centroids(result.camera, T_c_g, obj, uv, dot_radius))
        result = _calibrate(dets, found, image_size, distortion)
    return CameraCalibration(result, tuple(found), tuple(dets))


def _camera(
    side: str, detections, size, target: Board, min_pairs: int
) -> CameraCalibration:
    found = sum(d is not None for d in detections)
    if found < min_pairs:
        raise InvalidInputError(
            f"the {target_name(target)} was found in only {found} of {len(detections)} {side} "
            f"images; need at least {min_pairs}"
        )
    return calibrate_camera_views(detections, size, dot_radius=dot_radius(target))


def calibrate_rig_views(
    detections_l: Sequence[TargetPoints | None],
    detections_r: Sequence[TargetPoints | None],
    image_size_l: tuple[int, int],
    image_size_r: tuple[int, int],
    target: Board,
    *,
    refine_intrinsics: bool = True,
    min_pairs: int = MIN_PAIRS,
) -> RigCalibration:
    """Both cameras and the rig from the detections of each image pair (one entry per pair,
    (object points (N, 3) m, pixels (N, 2)) or None; image sizes (width, height) px).

    refine_intrinsics: refine both cameras with the rig (the default), else hold each camera's
    own calibration fixed as cv2.stereoCalibrate does by default (the rig's std then leave the
    intrinsics' uncertainty out). InvalidInputError when the target was found in fewer than
    `min_pairs` images of a camera or pairs.
    """
    if len(detections_l) != len(detections_r):
        raise InvalidInputError(
            f"{len(detections_l)} left images but {len(detections_r)} right images: the sets "
            "must pair up"
        )
    left = _camera("left", detections_l, image_size_l, target, min_pairs)
    right = _camera("right", detections_r, image_size_r, target, min_pairs)
    cam_l, cam_r = left.result.camera, right.result.camera
    sv = stereo_views(left.detections, right.detections, cam_l, cam_r,
                      board_symmetries(target))
    if len(sv.pairs) < min_pairs:
        raise InvalidInputError(
            f"the {target_name(target)} was found in both images of only {len(sv.pairs)} of "
            f"{len(detections_l)} pairs; need at least {min_pairs}"
        )
    stereo = calibrate_stereo(sv.object_points, sv.image_points_l, sv.image_points_r, cam_l,
                              cam_r, refine_intrinsics=refine_intrinsics)
    return RigCalibration(left, right, stereo, tuple(sv.pairs))


def calibrate_rig(
    images_l: Iterable[NDArray[np.uint8]],
    images_r: Iterable[NDArray[np.uint8]],
    target: Board,
    *,
    names_l: Sequence[str] | None = None,
    names_r: Sequence[str] | None = None,
    refine_intrinsics: bool = True,
    min_pairs: int = MIN_PAIRS,
) -> RigCalibration:
    """A stereo rig from image pairs (uint8 BGR (H, W, 3), pair k = images_l[k], images_r[k];
    iterables, so a file reader may yield them one at a time) of any board.

    names_l, names_r: the images' names in messages (default "image N"). The left images are
    all detected first, then the right ones; then `calibrate_rig_views`.
    """
    def detect(image: NDArray[np.uint8]) -> TargetPoints | None:
        return target_points(image, target)

    size_l, dets_l = detect_images(images_l, detect, names=names_l)
    size_r, dets_r = detect_images(images_r, detect, names=names_r)
    return calibrate_rig_views(dets_l, dets_r, size_l, size_r, target,
                               refine_intrinsics=refine_intrinsics, min_pairs=min_pairs)
