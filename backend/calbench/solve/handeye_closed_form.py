"""Closed forms of hand-eye calibration: the seeds of the refinement in `solve.handeye`.

Inputs are the absolute pairs of `solve.handeye`, A_i X B_i = Z (A_i the hand pose or its
inverse, B_i the target pose in the camera), (N, 4, 4) each. AX = XB methods work on the
relative motions of all pairs i < j, A_ij = A_j^-1 A_i and B_ij = B_j B_i^-1, which satisfy
A_ij X = X B_ij: Park & Martin (1994) vectorised in numpy (`PARK_NUMPY`, the default) and
OpenCV's `cv2.calibrateHandEye` methods by name (`HAND_EYE_METHODS`). AX = ZB methods solve
for X and Z at once: OpenCV's `cv2.calibrateRobotWorldHandEye` (`ROBOT_WORLD_METHODS`).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry import so3
from calbench.geometry.se3 import from_R_t, invert

PARK_NUMPY = "PARK_NUMPY"
HAND_EYE_METHODS = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI,
    "PARK": cv2.CALIB_HAND_EYE_PARK,
    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
    "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
ROBOT_WORLD_METHODS = {
    "SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    "LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
}


def park_martin(A: NDArray[np.float64], B: NDArray[np.float64]) -> NDArray[np.float64]:
    """X (4, 4) with A_ij X = X B_ij by Park & Martin (1994), all pairs i < j at once.

    A, B: (N, 4, 4) absolute pairs (A_i X B_i constant). The rotation vectors satisfy
    alpha_ij = R_X beta_ij, so R_X is the orthogonal Procrustes solution of
    M = sum beta_ij alpha_ij^T = U S V^T: R_X = V U^T (their (M^T M)^-1/2 M^T, with the sign
    of the last singular vector fixed so det R_X = +1); t_X is the least-squares solution of
    the stacked (I - R_Aij) t_X = t_Aij - R_X t_Bij, by its 3x3 normal equations. Same pairs
    and formulas as OpenCV's CALIB_HAND_EYE_PARK, without its per-pair loop.
    """
    i, j = np.triu_indices(len(A), 1)
    Ra_t = np.swapaxes(A[:, :3, :3], -1, -2)
    R_a = Ra_t[j] @ A[i, :3, :3]
    t_a = (Ra_t[j] @ (A[i, :3, 3] - A[j, :3, 3])[:, :, None])[:, :, 0]
    R_b = B[j, :3, :3] @ np.swapaxes(B[i, :3, :3], -1, -2)
    t_b = B[j, :3, 3] - np.einsum("nij,nj->ni", R_b, B[i, :3, 3])
    U, _, Vt = np.linalg.svd(so3.log(R_b).T @ so3.log(R_a))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    # sum (I - R)^T (I - R) = sum 2 I - R - R^T and sum (I - R)^T d = sum d - R^T d
    S = R_a.sum(axis=0)
    d = t_a - t_b @ R.T
    lhs = 2 * len(R_a) * np.eye(3) - S - S.T
    try:
        t = np.linalg.solve(lhs, d.sum(axis=0) - R_a.reshape(-1, 3).T @ d.ravel())
    except np.linalg.LinAlgError as exc:  # found by tests/cli/test_fuzz_cli.py
        raise DegenerateDataError(
            "the robot's motions rotate about one axis only (or not at all): the hand-eye "
            "translation along that axis is not determined; record poses rotating about two "
            "different axes"
        ) from exc
    return from_R_t(R, t)


def closed_form_axxb(
    A: NDArray[np.float64], B: NDArray[np.float64], method: str
) -> NDArray[np.float64]:
    """X (4, 4) of the absolute pairs A, B (N, 4, 4) by `method`: PARK_NUMPY or an OpenCV
    AX = XB method (HAND_EYE_METHODS); InvalidInputError for another name."""
    if method == PARK_NUMPY:
        return park_martin(A, B)
    if method not in HAND_EYE_METHODS:
        raise InvalidInputError(
            f"method must be one of {sorted([PARK_NUMPY, *HAND_EYE_METHODS])}, got {method!r}"
        )
    R, t = cv2.calibrateHandEye(
        list(A[:, :3, :3]), list(A[:, :3, 3:]), list(B[:, :3, :3]), list(B[:, :3, 3:]),
        method=HAND_EYE_METHODS[method],
    )
    return from_R_t(R, t.ravel())


def closed_form_axzb(
    A: NDArray[np.float64], B: NDArray[np.float64], method: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(X, Z) (4, 4) each of the absolute pairs A, B (N, 4, 4) by an OpenCV AX = ZB method
    (ROBOT_WORLD_METHODS); InvalidInputError for another name."""
    if method not in ROBOT_WORLD_METHODS:
        raise InvalidInputError(
            f"method must be one of {sorted(ROBOT_WORLD_METHODS)}, got {method!r}"
        )
    Ainv = invert(A)
    R_zi, t_zi, R_xi, t_xi = cv2.calibrateRobotWorldHandEye(
        list(B[:, :3, :3]), list(B[:, :3, 3:]), list(Ainv[:, :3, :3]), list(Ainv[:, :3, 3:]),
        method=ROBOT_WORLD_METHODS[method],
    )
    return invert(from_R_t(R_xi, t_xi.ravel())), invert(from_R_t(R_zi, t_zi.ravel()))
