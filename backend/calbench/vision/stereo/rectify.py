"""Rectified stereo: rectification maps, and the parallel-axis depth model of seed 002.

`rectify_stereo` wraps OpenCV's `stereoRectify` (camera 1 = left, R and T of T_r_l) and
`initUndistortRectifyMap`: after remapping, matches share an image row and depth follows from
the horizontal disparity alone.

The simple model of seed 002 (Eq. 1-3) assumes exactly that geometry without rectifying: two
identical, parallel pinholes a baseline L apart along x. With the disparity d = u_l - u_r
(pixels, positive for a point in front of a rig whose right camera sits at +x of the left),
Z = f L / d, X = x_i Z / f, Y = y_i Z / f, where (x_i, y_i) is the left pixel relative to
the left principal point; the point comes out in the left camera frame. The focal length f
in pixels is fitted from a target at known distances (seed 002 §3.2: 300 to 600 mm in 10 mm
steps). `parallel_model_deviation` measures how far the model is from the full calibrated rig.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import check_transform
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.stereo.triangulation import check_points_2d, normalised_points

SEED_DEPTHS = np.round(np.arange(0.30, 0.6001, 0.01), 3)
"""The target distances of seed 002 §3.2, metres."""


@dataclass(frozen=True)
class Rectification:
    """Rectifying rotations R_l, R_r (3, 3), projections P_l, P_r (3, 4), disparity-to-depth
    Q (4, 4), and the remap tables (map_x, map_y) float32 (H, W) of each image."""

    R_l: NDArray[np.float64]
    R_r: NDArray[np.float64]
    P_l: NDArray[np.float64]
    P_r: NDArray[np.float64]
    Q: NDArray[np.float64]
    maps_l: tuple[NDArray[np.float32], NDArray[np.float32]]
    maps_r: tuple[NDArray[np.float32], NDArray[np.float32]]

    def remap(self, image_l: NDArray, image_r: NDArray) -> tuple[NDArray, NDArray]:
        """Rectify a pair of images (H, W[, 3]) with bilinear interpolation."""
        return (
            cv2.remap(image_l, *self.maps_l, cv2.INTER_LINEAR),
            cv2.remap(image_r, *self.maps_r, cv2.INTER_LINEAR),
        )


def rectify_stereo(
    camera_l: CameraModel, camera_r: CameraModel, T_r_l: ArrayLike, *, alpha: float = 0.0
) -> Rectification:
    """Rectification of a calibrated rig (cv2.stereoRectify + initUndistortRectifyMap).

    T_r_l: (4, 4) metres; alpha: 0 keeps only valid pixels, 1 keeps every source pixel. The
    image size is the left camera's.
    """
    T = check_transform(T_r_l, "T_r_l")
    size = camera_l.image_size
    if min(size) <= 0:
        raise InvalidInputError("rectification needs the cameras' image_size")
    R_l, R_r, P_l, P_r, Q, _, _ = cv2.stereoRectify(
        camera_l.K,
        camera_l.dist,
        camera_r.K,
        camera_r.dist,
        size,
        T[:3, :3].copy(),
        T[:3, 3].reshape(3, 1).copy(),
        alpha=alpha,
    )
    maps_l = cv2.initUndistortRectifyMap(camera_l.K, camera_l.dist, R_l, P_l, size, cv2.CV_32FC1)
    maps_r = cv2.initUndistortRectifyMap(camera_r.K, camera_r.dist, R_r, P_r, size, cv2.CV_32FC1)
    return Rectification(R_l, R_r, P_l, P_r, Q, maps_l, maps_r)  # type: ignore[arg-type]


def rectify_points(
    rect: Rectification, camera: CameraModel, points_px: ArrayLike, side: str
) -> NDArray[np.float64]:
    """Map distorted pixels (N, 2) of the `side` ("left"/"right") camera to rectified pixels."""
    if side not in ("left", "right"):
        raise InvalidInputError(f"side must be 'left' or 'right', got {side!r}")
    R, P = (rect.R_l, rect.P_l) if side == "left" else (rect.R_r, rect.P_r)
    pts = check_points_2d(points_px, "points_px")
    if len(pts) == 0:
        return pts
    xh = np.column_stack([normalised_points(camera, pts), np.ones(len(pts))]) @ R.T
    return (xh / xh[:, 2:]) @ P[:2, :3].T


@dataclass(frozen=True)
class ParallelStereoModel:
    """The seed 002 model: f_px, baseline (m), left principal point (cx, cy) px; from the fit
    residuals_px (M,) of the disparities and f_seed_mean, the seed's mean of Z d / L."""

    f_px: float
    baseline: float
    cx: float
    cy: float
    residuals_px: NDArray[np.float64]
    f_seed_mean: float


def fit_parallel_focal(
    depths: ArrayLike, disparities: ArrayLike, baseline: float, *, principal_point=(0.0, 0.0)
) -> ParallelStereoModel:
    """Fit f (px) of Z = f L / d from a target at known depths (seed 002 Eq. 1, §3.2).

    depths: (M,) metres; disparities: (M,) u_l - u_r in pixels; baseline L in metres. f is the
    least-squares solution in disparity, d_i = f (L / Z_i), which weights the pixel noise
    evenly; the seed's plain mean of Z_i d_i / L is reported beside it.
    """
    Z = np.asarray(depths, dtype=np.float64).ravel()
    d = np.asarray(disparities, dtype=np.float64).ravel()
    if Z.shape != d.shape or Z.size < 1:
        raise InvalidInputError(f"need one disparity per depth, got {Z.size} and {d.size}")
    if not baseline > 0 or np.any(Z <= 0) or np.any(d <= 0):
        raise DegenerateDataError("depths, disparities and the baseline must all be positive")
    a = baseline / Z
    f = float(a @ d / (a @ a))
    return ParallelStereoModel(
        f_px=f,
        baseline=float(baseline),
        cx=float(principal_point[0]),
        cy=float(principal_point[1]),
        residuals_px=d - f * a,
        f_seed_mean=float(np.mean(Z * d / baseline)),
    )


def parallel_points(
    model: ParallelStereoModel, points_l: ArrayLike, points_r: ArrayLike
) -> NDArray[np.float64]:
    """3D points (N, 3), metres in the left camera frame, by seed 002 Eq. 1-3 from pixels (N, 2)."""
    ul = check_points_2d(points_l, "points_l")
    ur = check_points_2d(points_r, "points_r")
    d = ul[:, 0] - ur[:, 0]
    with np.errstate(divide="ignore"):
        Z = np.where(d > 0, model.f_px * model.baseline / d, np.inf)
    return np.column_stack(
        [(ul[:, 0] - model.cx) * Z / model.f_px, (ul[:, 1] - model.cy) * Z / model.f_px, Z]
    )


@dataclass(frozen=True)
class ParallelDeviation:
    """Error of the simple model against the rig, metres: RMS and max 3D distance and depth
    error over all sampled points, and the RMS 3D error per depth (D,)."""

    rms_m: float
    max_m: float
    depth_rms_m: float
    depth_max_m: float
    depths: NDArray[np.float64]
    per_depth_rms_m: NDArray[np.float64]


def parallel_model_deviation(
    model: ParallelStereoModel,
    camera_l: CameraModel,
    camera_r: CameraModel,
    T_r_l: ArrayLike,
    *,
    depths: ArrayLike | None = None,
    grid: tuple[int, int] = (9, 7),
) -> ParallelDeviation:
    """How far seed 002's model is from the full rig over the field of view.

    Points on a grid (cols, rows) of left-image rays at each depth (metres, left camera
    frame; 5 % margin) are projected into both cameras with the full model (K, distortion,
    T_r_l), the simple model recomputes them from those pixels, and the 3D differences are
    summarised; depths default to seed 002's 0.30 to 0.60 m in 10 mm steps. Points the right
    camera does not see are skipped.
    """
    T = check_transform(T_r_l, "T_r_l")
    w, h = camera_l.image_size
    us, vs = np.meshgrid(
        np.linspace(0.05 * w, 0.95 * w, grid[0]), np.linspace(0.05 * h, 0.95 * h, grid[1])
    )
    rays = normalised_points(camera_l, np.column_stack([us.ravel(), vs.ravel()]))
    zs = SEED_DEPTHS if depths is None else np.asarray(depths, dtype=np.float64).ravel()
    errs, depth_errs, per_depth = [], [], []
    for z in zs:
        P_l = np.column_stack([rays * z, np.full(len(rays), z)])
        ul = project_points(camera_l, P_l)
        ur = project_points(camera_r, P_l, T)
        seen = (ur[:, 0] >= 0) & (ur[:, 0] < w) & (ur[:, 1] >= 0) & (ur[:, 1] < h)
        est = parallel_points(model, ul[seen], ur[seen])
        e = np.linalg.norm(est - P_l[seen], axis=1)
        errs.append(e)
        depth_errs.append(np.abs(est[:, 2] - z))
        per_depth.append(np.sqrt(np.mean(e**2)) if e.size else np.nan)
    e_all, dz_all = np.concatenate(errs), np.concatenate(depth_errs)
    if e_all.size == 0:
        raise DegenerateDataError("no sampled point is seen by both cameras")
    return ParallelDeviation(
        rms_m=float(np.sqrt(np.mean(e_all**2))),
        max_m=float(np.max(e_all)),
        depth_rms_m=float(np.sqrt(np.mean(dz_all**2))),
        depth_max_m=float(np.max(dz_all)),
        depths=zs,
        per_depth_rms_m=np.asarray(per_depth),
    )
