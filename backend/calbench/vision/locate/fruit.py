"""Fruit localisation with a stereo rig, the pipeline of seed 002 (§2.1, Eq. 1-3).

1. Fruit blobs in the left and the right image (`detect.blobs.detect_blobs`, HSV masking).
2. Left-right matching: a left blob may pair with a right blob only if the right centre lies
   near the left centre's epipolar line (with a calibrated rig: the symmetric distance to the
   lines of F on undistorted centres; without one, the seed's row constraint |v_l - v_r|), has
   a positive disparity u_l - u_r, and a similar area (ratio within `max_area_ratio`). Among
   the admissible pairs, the one-to-one assignment of least total cost (epipolar distance over
   its tolerance plus the log area ratio) is taken (`scipy.optimize.linear_sum_assignment`).
3. 3D centre of each pair in the right (stereo) frame: optimal triangulation with the rig,
   with its covariance, or the seed's Z = f L / d model, whose left-camera point is moved to
   the right frame by the rig's nominal parallel offset (x - L).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from calbench.errors import InvalidInputError
from calbench.vision.detect.blobs import SEED_CHILI_HSV, BlobDetection, HSVBox, detect_blobs
from calbench.vision.stereo import (
    ParallelStereoModel,
    StereoRig,
    epipolar_errors,
    ideal_pixels,
    parallel_points,
    triangulate_points,
)


@dataclass(frozen=True)
class FruitMatch:
    """A fruit seen by both cameras: blob indices into the left and right detections, its
    centre point_r (3,) metres in the right frame, std (3,) metres (None with the simple
    model), disparity_px (u_l - u_r) and epipolar_px (distance used for the match)."""

    left: int
    right: int
    point_r: NDArray[np.float64]
    std: NDArray[np.float64] | None
    disparity_px: float
    epipolar_px: float


@dataclass(frozen=True)
class FruitLocalisation:
    """Matched fruit, both detections, and the blobs left without a partner."""

    fruits: tuple[FruitMatch, ...]
    left: BlobDetection
    right: BlobDetection
    unmatched_left: tuple[int, ...]
    unmatched_right: tuple[int, ...]

    @property
    def points_r(self) -> NDArray[np.float64]:
        """(N, 3) fruit centres in metres, right (stereo) frame."""
        return np.array([f.point_r for f in self.fruits]).reshape(-1, 3)


def match_blobs(
    centres_l: NDArray[np.float64],
    centres_r: NDArray[np.float64],
    areas_l: NDArray[np.float64],
    areas_r: NDArray[np.float64],
    *,
    rig: StereoRig | None = None,
    max_epipolar_px: float = 6.0,
    max_area_ratio: float = 2.0,
) -> tuple[list[tuple[int, int]], NDArray[np.float64]]:
    """One-to-one matches (i_left, j_right) of blob centres (N, 2) / (M, 2) px; see module.

    Returns the matched index pairs and the (N, M) epipolar distance matrix in pixels.
    """
    n, m = len(centres_l), len(centres_r)
    if n == 0 or m == 0:
        return [], np.zeros((n, m))
    if rig is not None:
        q_l, q_r = ideal_pixels(rig.camera_l, centres_l), ideal_pixels(rig.camera_r, centres_r)
        F, _ = rig.fundamental()
        ii, jj = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
        epi = epipolar_errors(F, q_l[ii.ravel()], q_r[jj.ravel()]).reshape(n, m)
    else:
        q_l, q_r = centres_l, centres_r
        epi = np.abs(q_l[:, None, 1] - q_r[None, :, 1])
    disparity = q_l[:, None, 0] - q_r[None, :, 0]
    log_ratio = np.abs(np.log(np.maximum(areas_l[:, None], 1e-9) / np.maximum(areas_r, 1e-9)))
    ok = (epi <= max_epipolar_px) & (disparity > 0) & (log_ratio <= np.log(max_area_ratio))
    big = 1e6
    cost = np.where(ok, epi / max_epipolar_px + log_ratio, big)
    rows, cols = linear_sum_assignment(cost)
    pairs = [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if ok[i, j]]
    return pairs, epi


def locate_fruit(
    image_l: NDArray[np.uint8],
    image_r: NDArray[np.uint8],
    *,
    rig: StereoRig | None = None,
    simple: ParallelStereoModel | None = None,
    boxes: Sequence[HSVBox] = SEED_CHILI_HSV,
    min_area_px: float = 30.0,
    max_epipolar_px: float = 6.0,
    pixel_std: float = 0.5,
) -> FruitLocalisation:
    """Fruit centres in 3D from a stereo pair of BGR images (H, W, 3) uint8 (seed 002).

    With `rig` (cameras and T_r_l) the matches use its epipolar geometry and the centres are
    triangulated with per-fruit std for `pixel_std` px of centre noise; with only `simple`
    the seed's row constraint and Z = f L / d are used. One of the two is required; when both
    are given the rig matches and the simple model computes the points.
    """
    if rig is None and simple is None:
        raise InvalidInputError("locate_fruit needs a calibrated rig or the simple model")
    det_l = detect_blobs(image_l, boxes, min_area_px=min_area_px)
    det_r = detect_blobs(image_r, boxes, min_area_px=min_area_px)
    areas_l = np.array([b.area_px for b in det_l.blobs])
    areas_r = np.array([b.area_px for b in det_r.blobs])
    pairs, epi = match_blobs(
        det_l.centres, det_r.centres, areas_l, areas_r, rig=rig, max_epipolar_px=max_epipolar_px
    )
    fruits: list[FruitMatch] = []
    if pairs:
        i, j = np.array(pairs).T
        c_l, c_r = det_l.centres[i], det_r.centres[j]
        if simple is not None:
            P = parallel_points(simple, c_l, c_r) - [simple.baseline, 0.0, 0.0]
            std = [None] * len(pairs)
        else:
            assert rig is not None
            tri = triangulate_points(
                rig.camera_l, rig.camera_r, rig.T_r_l, c_l, c_r, pixel_std=pixel_std
            )
            P, std = tri.points_r, list(tri.std)
        for k, (a, b) in enumerate(pairs):
            fruits.append(
                FruitMatch(
                    left=a,
                    right=b,
                    point_r=P[k],
                    std=std[k],
                    disparity_px=float(c_l[k, 0] - c_r[k, 0]),
                    epipolar_px=float(epi[a, b]),
                )
            )
    used_l = {a for a, _ in pairs}
    used_r = {b for _, b in pairs}
    return FruitLocalisation(
        fruits=tuple(fruits),
        left=det_l,
        right=det_r,
        unmatched_left=tuple(k for k in range(len(det_l.blobs)) if k not in used_l),
        unmatched_right=tuple(k for k in range(len(det_r.blobs)) if k not in used_r),
    )
