"""Epipolar geometry of a stereo pair: fundamental and essential matrices and relative pose.

Frames and convention (seed 000 §3.2): the right camera `r` is the stereo frame; T_r_l maps
left-camera points into it, and T_l_r = inv(T_r_l) = [R | t]. With x_l, x_r the normalised
homogeneous image points of one scene point and q_l, q_r the ideal (undistorted) pixels, the
epipolar constraint used throughout calbench is the seed's Eq. 10

    [q_l; 1]^T F [q_r; 1] = 0,    x_l^T E x_r = 0,    E = [t]_x R,    F = K_l^-T E K_r^-1,

so E = K_l^T F K_r (Eq. 12a). OpenCV's `stereoCalibrate` (camera 1 = left) returns the
transpose of each: F_cv = F^T, E_cv = E^T.

The linear estimate of the seed: the normalised 8-point F (Eq. 11, optionally inside RANSAC),
E from F, and its SVD into the four (R, t) candidates, of which the one that puts the points in
front of both cameras is kept (Eq. 12).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import check_transform, invert
from calbench.geometry.so3 import skew
from calbench.vision.camera import CameraModel
from calbench.vision.stereo.triangulation import (
    check_points_2d,
    triangulate_linear,
)


@dataclass(frozen=True)
class FundamentalFit:
    """F (3, 3), unit Frobenius norm, with [q_l 1] F [q_r 1]^T = 0; inliers (N,) bool."""

    F: NDArray[np.float64]
    inliers: NDArray[np.bool_]


def fundamental_from_rig(
    camera_l: CameraModel, camera_r: CameraModel, T_r_l: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """F and E (3, 3) of a rig (seed 000 Eq. 10, 12a): E = [t_l_r]_x R_l_r, F = K_l^-T E K_r^-1.

    T_r_l: (4, 4) metres. E keeps the metric scale (its singular values are |t|, |t|, 0); both
    satisfy the module's constraint [q_l 1] F [q_r 1]^T = 0 on ideal pixels.
    """
    T_l_r = invert(check_transform(T_r_l, "T_r_l"))
    E = skew(T_l_r[:3, 3]) @ T_l_r[:3, :3]
    F = np.linalg.inv(camera_l.K).T @ E @ np.linalg.inv(camera_r.K)
    return F, E


def _hartley(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The similarity moving q to zero mean and mean distance sqrt(2)."""
    c = q.mean(axis=0)
    d = np.mean(np.linalg.norm(q - c, axis=1))
    s = np.sqrt(2.0) / max(d, 1e-12)
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _eight_point(q_l: NDArray[np.float64], q_r: NDArray[np.float64]) -> NDArray[np.float64]:
    N_l, N_r = _hartley(q_l), _hartley(q_r)
    h_l = np.column_stack([q_l, np.ones(len(q_l))]) @ N_l.T
    h_r = np.column_stack([q_r, np.ones(len(q_r))]) @ N_r.T
    A = (h_l[:, :, None] * h_r[:, None, :]).reshape(-1, 9)
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    U, S, Vt2 = np.linalg.svd(Vt[-1].reshape(3, 3))
    F = N_l.T @ (U @ np.diag([S[0], S[1], 0.0]) @ Vt2) @ N_r
    return F / np.linalg.norm(F)


def fundamental_8point(
    points_l: ArrayLike, points_r: ArrayLike, *, ransac: bool = False, threshold_px: float = 1.0
) -> FundamentalFit:
    """Normalised 8-point F from matched ideal pixels (seed 000 Eq. 10-11).

    points_l, points_r: (N, 2) undistorted pixels, N >= 8, row i matching row i. Hartley
    normalisation, SVD of the (N, 9) system A_f f = 0, rank 2 enforced. With ransac=True the
    inliers come from OpenCV's RANSAC (threshold in pixels to the epipolar line) and F is refit
    on them by the 8-point algorithm.
    """
    q_l = check_points_2d(points_l, "points_l")
    q_r = check_points_2d(points_r, "points_r")
    if len(q_l) != len(q_r):
        raise InvalidInputError(f"points_l ({len(q_l)}) and points_r ({len(q_r)}) must pair up")
    if len(q_l) < 8:
        raise DegenerateDataError(f"the 8-point algorithm needs >= 8 matches, got {len(q_l)}")
    inliers = np.ones(len(q_l), dtype=bool)
    if ransac:
        _, mask = cv2.findFundamentalMat(q_r, q_l, cv2.FM_RANSAC, threshold_px, 0.999)
        if mask is None or int(mask.sum()) < 8:
            raise DegenerateDataError("RANSAC found fewer than 8 matches consistent with one F")
        inliers = mask.ravel().astype(bool)
    return FundamentalFit(F=_eight_point(q_l[inliers], q_r[inliers]), inliers=inliers)


def essential_from_fundamental(F: ArrayLike, K_l: ArrayLike, K_r: ArrayLike) -> NDArray[np.float64]:
    """E = K_l^T F K_r (seed 000 Eq. 12a), projected onto the essential manifold (1, 1, 0)."""
    E = np.asarray(K_l, dtype=np.float64).T @ np.asarray(F) @ np.asarray(K_r, dtype=np.float64)
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def decompose_essential(
    E: ArrayLike, x_l: ArrayLike, x_r: ArrayLike
) -> tuple[NDArray[np.float64], int]:
    """Split E into T_r_l (unit baseline) by SVD, choosing the candidate by cheirality (Eq. 12).

    x_l, x_r: (N, 2) normalised image coordinates of matches. Of the four (R, t) candidates
    of E = [t]_x R, the one that puts the most points in front of both cameras wins. Returns
    (T_r_l (4, 4) with |t| = 1, number of points in front).
    """
    U, _, Vt = np.linalg.svd(np.asarray(E, dtype=np.float64))
    U = U * np.sign(np.linalg.det(U))
    Vt = Vt * np.sign(np.linalg.det(Vt))
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    best: tuple[int, NDArray[np.float64]] | None = None
    for R in (U @ W @ Vt, U @ W.T @ Vt):
        t = U[:, 2]
        X_r = triangulate_linear(np.column_stack([R, t]), np.eye(3, 4), x_l, x_r)
        z_r, z_l = X_r[:, 2], (X_r @ R.T + t)[:, 2]
        # the DLT under [R | -t] is exactly -X_r (its system is the same with b negated)
        for sign in (1.0, -1.0):
            n_front = int(np.sum((sign * z_r > 0) & (sign * z_l > 0)))
            if best is None or n_front > best[0]:
                T_l_r = np.eye(4)
                T_l_r[:3, :3], T_l_r[:3, 3] = R, sign * t
                best = (n_front, invert(T_l_r))
    assert best is not None
    return best[1], best[0]


def epipolar_errors(F: ArrayLike, q_l: ArrayLike, q_r: ArrayLike) -> NDArray[np.float64]:
    """Symmetric epipolar distance (N,) in pixels of matched ideal pixels (N, 2).

    sqrt((d_l^2 + d_r^2) / 2) with d_l the distance of q_l to the line F q_r and d_r that of
    q_r to the line F^T q_l.
    """
    F = np.asarray(F, dtype=np.float64)
    p_l, p_r = check_points_2d(q_l, "q_l"), check_points_2d(q_r, "q_r")
    h_l = np.column_stack([p_l, np.ones(len(p_l))])
    h_r = np.column_stack([p_r, np.ones(len(p_r))])
    line_l = h_r @ F.T
    line_r = h_l @ F
    alg = np.sum(h_l * line_l, axis=1)
    d_l = alg / np.linalg.norm(line_l[:, :2], axis=1)
    d_r = alg / np.linalg.norm(line_r[:, :2], axis=1)
    return np.sqrt((d_l**2 + d_r**2) / 2.0)
