"""Triangulation of matched points seen by a calibrated stereo rig, with per-point uncertainty.

The right camera is the stereo frame: a point X_r (metres, right camera frame) is seen by the
right camera directly and by the left camera as X_l = T_l_r X_r with T_l_r = inv(T_r_l).
Pixel observations are first undistorted to ideal (distortion-free) pixels of each camera's K,
so the two cameras become pinholes P_r = K_r [I | 0] and P_l = K_l [R_l_r | t_l_r].

`linear` is the homogeneous DLT (the stacked rows x P_3 - P_1, y P_3 - P_2, solved by SVD);
`optimal` starts from it and runs a few Gauss-Newton steps on the reprojection error in both
images, which is the maximum-likelihood point under isotropic pixel noise. The covariance of
each point is sigma^2 (J^T J)^-1 with J the (4, 3) Jacobian of the two reprojections at the
solution (the pixel noise propagated through the triangulation to first order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import check_transform, invert
from calbench.vision.camera import CameraModel, undistort_points


@dataclass(frozen=True)
class Triangulation:
    """Triangulated points and their evidence.

    points_r: (N, 3) metres in the right (stereo) frame; cov: (N, 3, 3) m^2 covariance of each
    point for the given pixel noise; reprojection_px: (N,) RMS over the four image coordinates
    of the reprojection error in ideal pixels; in_front: (N,) bool, positive depth in both
    cameras.
    """

    points_r: NDArray[np.float64]
    cov: NDArray[np.float64]
    reprojection_px: NDArray[np.float64]
    in_front: NDArray[np.bool_]

    @property
    def std(self) -> NDArray[np.float64]:
        """(N, 3) standard deviation of x, y, z in metres."""
        return np.sqrt(np.einsum("nii->ni", self.cov))


def check_points_2d(points: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return `points` as a finite (N, 2) float64 array or raise InvalidInputError."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 3 and arr.shape[1:] == (1, 2):  # OpenCV's (N, 1, 2)
        arr = arr[:, 0, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidInputError(f"{name} must be an (N, 2) array of pixels, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    return arr


def normalised_points(camera: CameraModel, points_px: ArrayLike) -> NDArray[np.float64]:
    """Undistort pixels (N, 2) to normalised image coordinates (N, 2) = (X/Z, Y/Z)."""
    pts = check_points_2d(points_px, "points")
    return undistort_points(camera, pts)


def ideal_from_normalised(camera: CameraModel, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Ideal pixels (N, 2) of normalised image coordinates x (N, 2): K alone, no distortion.

    For a caller that needs both, so that the pixels are undistorted once."""
    return x @ camera.K[:2, :2].T + camera.K[:2, 2]


def ideal_pixels(camera: CameraModel, points_px: ArrayLike) -> NDArray[np.float64]:
    """Undistorted pixels (N, 2) of distorted pixels (N, 2) under the same K."""
    return ideal_from_normalised(camera, normalised_points(camera, points_px))


def _solve_normal(Jt: NDArray[np.float64], rt: NDArray[np.float64], eps: float):
    """x (N, 3) solving (J^T J + eps I) x = J^T r for each of N stacks J (k, 3), r (k,),
    given transposed as Jt (3, k, N) and rt (k, N).

    The 3x3 systems are solved in closed form (adjugate over determinant), entry by entry
    over all points at once (the sums run over the short axis k): several times faster than
    numpy's batched einsum and solve.
    """
    c0, c1, c2 = Jt
    a00, a11, a22 = (c0 * c0).sum(0) + eps, (c1 * c1).sum(0) + eps, (c2 * c2).sum(0) + eps
    a01, a02, a12 = (c0 * c1).sum(0), (c0 * c2).sum(0), (c1 * c2).sum(0)
    g0, g1, g2 = (c0 * rt).sum(0), (c1 * rt).sum(0), (c2 * rt).sum(0)
    m00, m11, m22 = a11 * a22 - a12 * a12, a00 * a22 - a02 * a02, a00 * a11 - a01 * a01
    m01, m02, m12 = a02 * a12 - a01 * a22, a01 * a12 - a02 * a11, a02 * a01 - a00 * a12
    det = a00 * m00 + a01 * m01 + a02 * m02
    # an exactly singular system (a point at infinity) gives very large coordinates, not NaN
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    x = np.column_stack(
        [
            m00 * g0 + m01 * g1 + m02 * g2,
            m01 * g0 + m11 * g1 + m12 * g2,
            m02 * g0 + m12 * g1 + m22 * g2,
        ]
    )
    return x / det[:, None]


def triangulate_linear(
    P_a: NDArray[np.float64], P_b: NDArray[np.float64], x_a: ArrayLike, x_b: ArrayLike
) -> NDArray[np.float64]:
    """Homogeneous DLT of matches x_a, x_b (N, 2) under projections P_a, P_b (3, 4) -> (N, 3).

    Coordinates are those of the projections (pixels for K [R | t], normalised for [R | t]).
    Points near infinity come back with very large coordinates rather than NaN.
    """
    x_a = np.asarray(x_a, dtype=np.float64)
    x_b = np.asarray(x_b, dtype=np.float64)
    # the DLT rows x P_3 - P_1, y P_3 - P_2 of both views, laid out (column of P, row, point)
    xs = np.stack([x_a[:, 0], x_a[:, 1], x_b[:, 0], x_b[:, 1]])
    P3 = np.column_stack([P_a[2], P_a[2], P_b[2], P_b[2]])
    P12 = np.column_stack([P_a[0], P_a[1], P_b[0], P_b[1]])
    A = P3[:, :, None] * xs[None] - P12[:, :, None]
    # the homogeneous system with X_h = (X, 1): rows A[:3] X = -A[3], by its normal
    # equations (batched 3x3 solves; much faster than a batched SVD and equal for finite points)
    return _solve_normal(A[:3], -A[3], 1e-18)


def _pinhole_residuals(
    K: NDArray[np.float64], R: NDArray[np.float64], t: NDArray[np.float64], X: NDArray, u: NDArray
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Residuals (2, N), Jacobians (3, 2, N) w.r.t. X and depths (N,) of K [R | t] at X.

    Laid out (coordinate of X, image axis, point), the order `_solve_normal` sums in.
    """
    x, y, z = (X @ R.T + t).T
    zs = np.where(np.abs(z) < 1e-12, 1e-12, z)
    fx, fy = K[0, 0], K[1, 1]
    r = np.stack([fx * x / zs + K[0, 2] - u[:, 0], fy * y / zs + K[1, 2] - u[:, 1]])
    # d(u, v)/dX_c is [[fx/z, 0, -fx x/z^2], [0, fy/z, -fy y/z^2]]; times R for dX
    du_dz, dv_dz = -fx * x / zs**2, -fy * y / zs**2
    J = np.empty((3, 2, len(X)))
    J[:, 0] = R[0][:, None] * (fx / zs) + R[2][:, None] * du_dz
    J[:, 1] = R[1][:, None] * (fy / zs) + R[2][:, None] * dv_dz
    return r, J, z


def triangulate_ideal(
    K_l: NDArray[np.float64],
    K_r: NDArray[np.float64],
    T_l_r: NDArray[np.float64],
    u_l: NDArray[np.float64],
    u_r: NDArray[np.float64],
    iterations: int = 8,
) -> NDArray[np.float64]:
    """Points (N, 3) m in the right frame from ideal (undistorted) pixels u_l, u_r (N, 2).

    The DLT, then up to `iterations` Gauss-Newton steps on the reprojection error in both
    pinholes K_l [R_l_r | t_l_r] and K_r [I | 0] (0: the DLT alone); no covariances.
    """
    R_l, t_l = T_l_r[:3, :3], T_l_r[:3, 3]
    I3, z3 = np.eye(3), np.zeros(3)
    X = triangulate_linear(K_l @ np.column_stack([R_l, t_l]), K_r @ np.eye(3, 4), u_l, u_r)
    for _ in range(iterations):
        r_l, J_l, _ = _pinhole_residuals(K_l, R_l, t_l, X, u_l)
        r_r, J_r, _ = _pinhole_residuals(K_r, I3, z3, X, u_r)
        step = _solve_normal(np.concatenate([J_l, J_r], axis=1), -np.vstack([r_l, r_r]), 1e-12)
        X = X + step
        if np.max(np.abs(step), initial=0.0) < 1e-10:  # metres: far below any noise
            break
    return X


def triangulate_points(
    camera_l: CameraModel,
    camera_r: CameraModel,
    T_r_l: ArrayLike,
    points_l: ArrayLike,
    points_r: ArrayLike,
    *,
    method: str = "optimal",
    pixel_std: float = 1.0,
    iterations: int = 8,
) -> Triangulation:
    """Triangulate matched pixels into the right (stereo) frame, with covariances.

    points_l, points_r: (N, 2) distorted pixels in the left and right images, row i of one
    matching row i of the other; T_r_l: (4, 4) left-to-right transform, metres. method:
    "linear" (DLT) or "optimal" (DLT then Gauss-Newton on the reprojection error in both
    images). pixel_std: per-axis pixel noise std used for the covariance (pass the
    calibration's RMS). Returns a Triangulation with points (N, 3) in metres.
    """
    if method not in ("linear", "optimal"):
        raise InvalidInputError(f"method must be 'linear' or 'optimal', got {method!r}")
    T_l_r = invert(check_transform(T_r_l, "T_r_l"))
    u_l = ideal_pixels(camera_l, points_l)
    u_r = ideal_pixels(camera_r, points_r)
    if len(u_l) != len(u_r):
        raise InvalidInputError(
            f"points_l and points_r must pair up row by row, got {len(u_l)} and {len(u_r)}"
        )
    X = triangulate_ideal(
        camera_l.K, camera_r.K, T_l_r, u_l, u_r, iterations if method == "optimal" else 0
    )
    R_l, t_l = T_l_r[:3, :3], T_l_r[:3, 3]
    I3, z3 = np.eye(3), np.zeros(3)
    r_l, J_l, z_l = _pinhole_residuals(camera_l.K, R_l, t_l, X, u_l)
    r_r, J_r, z_r = _pinhole_residuals(camera_r.K, I3, z3, X, u_r)
    J = np.concatenate([J_l, J_r], axis=1)  # (3, 4, N)
    JtJ = np.einsum("ikn,jkn->nij", J, J)
    try:
        cov = pixel_std**2 * np.linalg.inv(JtJ)
    except np.linalg.LinAlgError as exc:
        raise DegenerateDataError(
            "a point lies on the baseline and cannot be triangulated"
        ) from exc
    reproj = np.sqrt(np.mean(np.vstack([r_l, r_r]) ** 2, axis=0))
    return Triangulation(
        points_r=X, cov=cov, reprojection_px=reproj, in_front=(z_l > 0) & (z_r > 0)
    )
