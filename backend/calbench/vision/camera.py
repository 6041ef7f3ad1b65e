"""The pinhole camera with OpenCV's radial-tangential lens distortion.

A point p_c = (X, Y, Z) in the camera frame (metres, z forward, x right, y down) projects to
x = X/Z, y = Y/Z, is distorted with k1, k2, p1, p2, k3 (and optionally the rational k4, k5, k6),
then mapped by K to pixels (u, v); pixel (0, 0) is the centre of the top-left pixel (seed 000
Eq. 2 with OpenCV's distortion). `dist` is in OpenCV's order (k1, k2, p1, p2, k3[, k4, k5, k6]).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError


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
    T = np.eye(4) if T_c_w is None else np.asarray(T_c_w, dtype=np.float64)
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    uv, _ = cv2.projectPoints(pts, rvec, T[:3, 3], camera.K, camera.dist)
    return uv.reshape(-1, 2)
