"""The perspective (and lens) bias of dot centroids, and its removal.

A dot detector measures the area centroid of each imaged disc, but under perspective the image
of a circle is an ellipse whose centre is not the image of the circle's centre (the eccentricity
error), and lens distortion bends the ellipse further. For dots of radius r at depth Z the
offset grows like (r / Z)^2 f tan(tilt) and reaches tenths of a pixel on large, tilted dots:
enough to bias a calibration well past its predicted std.

`centroid_offsets` gives, for a camera, a target pose and the dot centres, each imaged disc's
area centroid minus the projected centre: exactly, through the full distorted model, as the
centroid of the projected boundary polygon (`pinhole_centroid_offsets` gives the closed form of
the undistorted case, the centre of the image conic H^-T C H^-1). `corrected_centroids` removes
the offsets from observed centroids given the current pose estimate; alternating it with a
calibration converges in two rounds, since the offsets depend only weakly on the pose.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import check_transform
from calbench.vision.camera import CameraModel, project_points


def _check(T_c_g: ArrayLike, centres_g: ArrayLike, radius: float):
    T = check_transform(T_c_g, "T_c_g")
    c = np.asarray(centres_g, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 3:
        raise InvalidInputError(f"centres_g must be (N, 3) metres, got shape {c.shape}")
    if not radius >= 0:
        raise InvalidInputError(f"the dot radius must be >= 0 m, got {radius}")
    return T, c


def _polygon_centroids(uv: NDArray[np.float64]) -> NDArray[np.float64]:
    """Area centroids (N, 2) of N closed polygons given as vertices (N, M, 2)."""
    x, y = uv[..., 0], uv[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    six_area = 3.0 * cross.sum(axis=1)
    return (
        np.column_stack([((x + xn) * cross).sum(axis=1), ((y + yn) * cross).sum(axis=1)])
        / (six_area[:, None])
    )


def centroid_offsets(
    camera: CameraModel,
    T_c_g: ArrayLike,
    centres_g: ArrayLike,
    radius: float,
    *,
    n_boundary: int = 64,
) -> NDArray[np.float64]:
    """Image centroid of each projected disc minus its projected centre, (N, 2) pixels.

    camera: the (distorted) camera; T_c_g (4, 4): target frame to camera, metres; centres_g
    (N, 3): dot centres in the target frame (z = 0, as `DotGrid.object_points()`); radius: the
    dots' radius in metres. Each circle's boundary is sampled at n_boundary points, projected
    with `project_points` (the full distortion model, seed 000 Eq. 2) and the area centroid of
    the polygon taken. The vertices lie on a circle of slightly larger radius, so that the
    polygon has the disc's area: this cancels the inscribed polygon's shrinkage to first order
    and leaves an error of O(n_boundary^-4) of the offset (see the tests: < 1e-4 px at 64).
    """
    T, c = _check(T_c_g, centres_g, radius)
    if n_boundary < 8:
        raise InvalidInputError(f"n_boundary must be >= 8, got {n_boundary}")
    if len(c) == 0:
        return np.zeros((0, 2))
    theta = 2.0 * np.pi * np.arange(n_boundary) / n_boundary
    # an n-gon inscribed in radius rho has area n rho^2 sin(2 pi / n) / 2 = pi r^2
    rho = radius * np.sqrt(2.0 * np.pi / (n_boundary * np.sin(2.0 * np.pi / n_boundary)))
    ring = rho * np.column_stack([np.cos(theta), np.sin(theta), np.zeros(n_boundary)])
    ring_w = c[:, None, :] + ring[None, :, :]  # the circles lie in the target plane z = 0
    uv = project_points(camera, np.vstack([c, ring_w.reshape(-1, 3)]), T)
    centre_px, boundary = uv[: len(c)], uv[len(c) :].reshape(len(c), n_boundary, 2)
    return _polygon_centroids(boundary) - centre_px


def pinhole_centroid_offsets(
    K: ArrayLike, T_c_g: ArrayLike, centres_g: ArrayLike, radius: float
) -> NDArray[np.float64]:
    """Closed form of `centroid_offsets` for an undistorted camera K (3, 3), (N, 2) pixels.

    The circle (X - cx)^2 + (Y - cy)^2 = r^2 in the target plane is the conic C (3, 3); under
    the plane's homography H = K [r1 r2 t] it images to the conic H^-T C H^-1, an ellipse whose
    centre -A^-1 b (A its upper-left 2 x 2 block, b its last column's first two entries) is the
    area centroid of the imaged disc. Minus H (cx, cy, 1), dehomogenised.
    """
    T, c = _check(T_c_g, centres_g, radius)
    K = np.asarray(K, dtype=np.float64)
    H = K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
    Hinv = np.linalg.inv(H)
    C = np.zeros((len(c), 3, 3))
    C[:, 0, 0] = C[:, 1, 1] = 1.0
    C[:, 0, 2] = C[:, 2, 0] = -c[:, 0]
    C[:, 1, 2] = C[:, 2, 1] = -c[:, 1]
    C[:, 2, 2] = c[:, 0] ** 2 + c[:, 1] ** 2 - radius**2
    Ci = Hinv.T @ C @ Hinv
    centre_ellipse = -np.linalg.solve(Ci[:, :2, :2], Ci[:, :2, 2:3])[..., 0]
    p = np.column_stack([c[:, :2], np.ones(len(c))]) @ H.T
    return centre_ellipse - p[:, :2] / p[:, 2:3]


def corrected_centroids(
    camera: CameraModel,
    T_c_g: ArrayLike,
    centres_g: ArrayLike,
    uv_obs: ArrayLike,
    radius: float,
) -> NDArray[np.float64]:
    """Observed dot centroids (N, 2) px moved to the projections of the dots' centres.

    uv_obs - centroid_offsets(camera, T_c_g, centres_g, radius): T_c_g (4, 4) is the current
    estimate of the target pose (e.g. from a first calibration on the raw centroids), centres_g
    (N, 3) the dot centres in the target frame (metres), row i of uv_obs seeing centre i.
    """
    uv = np.asarray(uv_obs, dtype=np.float64)
    c = np.asarray(centres_g, dtype=np.float64)
    if uv.shape != (len(c), 2):
        raise InvalidInputError(
            f"uv_obs must be (N, 2) px with one row per dot centre (N = {len(c)}), "
            f"got shape {uv.shape}"
        )
    return uv - centroid_offsets(camera, T_c_g, c, radius)
