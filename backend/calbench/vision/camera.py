"""The pinhole camera with OpenCV's radial-tangential lens distortion.

A point p_c = (X, Y, Z) in the camera frame (metres, z forward, x right, y down) projects to
x = X/Z, y = Y/Z, is distorted with k1, k2, p1, p2, k3 (and optionally the rational k4, k5, k6),
then mapped by K to pixels (u, v); pixel (0, 0) is the centre of the top-left pixel (seed 000
Eq. 2 with OpenCV's distortion). `dist` is in OpenCV's order (k1, k2, p1, p2, k3[, k4, k5, k6]).

`project_points` maps points to pixels; `undistort_points` and `unproject_points` invert it
(pixels to normalised coordinates, unit rays or points at a depth); `undistort_maps` /
`undistort_image` remove the distortion from images; `projection_jacobians` gives the
derivatives of the pixels with respect to the pose, the intrinsics and the distortion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import to_rotvec_t


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera.

    K: (3, 3) camera matrix in pixels; dist: (5,) or (8,) OpenCV distortion coefficients;
    image_size: (width, height) in pixels.
    """

    K: NDArray[np.float64]
    dist: NDArray[np.float64] = field(default_factory=lambda: np.zeros(5))
    image_size: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        dist = np.asarray(self.dist, dtype=np.float64).ravel()
        if K.shape != (3, 3):
            raise InvalidInputError(f"K must be 3x3, got shape {K.shape}")
        if dist.size not in (4, 5, 8):
            raise InvalidInputError(f"dist must have 4, 5 or 8 coefficients, got {dist.size}")
        if dist.size == 4:
            dist = np.append(dist, 0.0)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])


def project_points(
    camera: CameraModel, points: ArrayLike, T_c_w: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Project points (N, 3) in metres to distorted pixels (N, 2).

    Points are in frame w and mapped to the camera by T_c_w (4, 4); without T_c_w they are
    already in the camera frame. Uses `cv2.projectPoints`.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rvec, tvec = _split_T(T_c_w)
    uv, _ = cv2.projectPoints(pts, rvec, tvec, camera.K, camera.dist)
    return uv.reshape(-1, 2)  # type: ignore[return-value]


def _split_T(T_c_w: ArrayLike | None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """OpenCV's (rvec, tvec) of T_c_w, the identity when None."""
    if T_c_w is None:
        return np.zeros(3), np.zeros(3)
    return to_rotvec_t(T_c_w)


def undistort_points(camera: CameraModel, pixels: ArrayLike) -> NDArray[np.float64]:
    """Distorted pixels (N, 2) to normalised image coordinates (N, 2), x = X/Z, y = Y/Z.

    Inverts the lens distortion with `cv2.undistortPoints`, iterated to convergence (its
    default of 5 fixed iterations leaves pixel-level errors near the corners of strongly
    distorted images); the inverse of `project_points` for points in front of the camera. The
    result is unitless, in the camera frame (x right, y down).
    """
    uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
    if uv.shape[0] == 0:
        return np.zeros((0, 2))
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    xy = cv2.undistortPoints(uv, camera.K, camera.dist, None, None, None, criteria)
    return xy.reshape(-1, 2)  # type: ignore[return-value]


def unproject_points(
    camera: CameraModel, pixels: ArrayLike, depth: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Distorted pixels (N, 2) to unit rays (N, 3), or to points (N, 3) at a depth.

    Without `depth` the result is the unit direction of each pixel's ray in the camera frame;
    with `depth` (scalar or (N,), metres along the optical axis z) it is the 3D point
    (x Z, y Z, Z). The inverse of `project_points` (seed 000 Eq. 2 and the distortion model).
    """
    xy = undistort_points(camera, pixels)
    rays = np.column_stack([xy, np.ones(len(xy))])
    if depth is None:
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)
    return rays * np.asarray(depth, dtype=np.float64).reshape(-1, 1)


def undistort_maps(
    camera: CameraModel, K_new: ArrayLike | None = None
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Remap tables (map_x, map_y), each (H, W) float32, that remove the lens distortion.

    `cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR)` gives the image an ideal pinhole camera
    with matrix `K_new` (default: the camera's K) would see. Uses `cv2.initUndistortRectifyMap`.
    """
    K_out = camera.K if K_new is None else np.asarray(K_new, dtype=np.float64)
    return cv2.initUndistortRectifyMap(  # type: ignore[return-value]
        camera.K, camera.dist, None, K_out, camera.image_size, cv2.CV_32FC1
    )


def undistort_image(
    camera: CameraModel, image: NDArray[np.uint8], K_new: ArrayLike | None = None
) -> NDArray[np.uint8]:
    """The image (H, W[, 3]) with the lens distortion removed (see `undistort_maps`)."""
    map_x, map_y = undistort_maps(camera, K_new)
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR)  # type: ignore[return-value]


@dataclass(frozen=True)
class ProjectionJacobians:
    """Derivatives of the projected pixels (N, 2), flattened to 2N rows (u0, v0, u1, ...).

    pose: (2N, 6) w.r.t. (rvec, tvec) of T_c_w (rotation vector in rad, translation in m);
    intrinsics: (2N, 4) w.r.t. (fx, fy, cx, cy); dist: (2N, n_dist) w.r.t. the coefficients
    in OpenCV's order.
    """

    pixels: NDArray[np.float64]
    pose: NDArray[np.float64]
    intrinsics: NDArray[np.float64]
    dist: NDArray[np.float64]


def projection_jacobians(
    camera: CameraModel, points: ArrayLike, T_c_w: ArrayLike | None = None
) -> ProjectionJacobians:
    """Pixels (N, 2) of points (N, 3) in frame w and their Jacobians (see ProjectionJacobians).

    The pose is parametrised as OpenCV's rotation vector and translation of T_c_w; the
    derivatives are `cv2.projectPoints`' analytic ones.
    """
    rvec, tvec = _split_T(T_c_w)
    return projection_jacobians_rt(camera.K, camera.dist, points, rvec, tvec)


def projection_jacobians_rt(
    K: NDArray[np.float64],
    dist: NDArray[np.float64],
    points: ArrayLike,
    rvec: NDArray[np.float64],
    tvec: NDArray[np.float64],
) -> ProjectionJacobians:
    """`projection_jacobians` for a pose given as rvec (3,) rad and tvec (3,) m."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    uv: NDArray[np.float64]
    J: NDArray[np.float64]
    uv, J = cv2.projectPoints(pts, rvec, tvec, K, dist)  # type: ignore[assignment]
    return ProjectionJacobians(
        pixels=uv.reshape(-1, 2), pose=J[:, :6], intrinsics=J[:, 6:10], dist=J[:, 10:]
    )
