"""Zhang's closed form for a camera from views of a planar target (seed 000 §3.1).

Per view a normalised-DLT homography H_j ~ K [r1 r2 t] between the target plane and the
image (Eq. 3-4); from M >= 3 of them the closed form for D = K^-T K^-1 (Eq. 6-7) and K by
Cholesky (Eq. 8); then each view's R, t from K^-1 H_j (Eq. 9). Distortion is ignored: this is
the seed of the refinement in `vision.intrinsics`.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.errors import DegenerateDataError
from calbench.geometry import so3
from calbench.geometry.se3 import nearest_rotation


def homography_dlt(xy: NDArray[np.float64], uv: NDArray[np.float64]) -> NDArray[np.float64]:
    """The homography H (3, 3), uv ~ H [x, y, 1], by the normalised DLT (seed 000 Eq. 3-4).

    xy: (N, 2) target-plane points; uv: (N, 2) pixels; N >= 4. Both point sets are translated
    and scaled (Hartley) before solving A_h h = 0 as the eigenvector of A_h^T A_h with the
    smallest eigenvalue (Eq. 20-22).
    """

    def normaliser(p: NDArray[np.float64]) -> NDArray[np.float64]:
        c = p.mean(axis=0)
        s = np.sqrt(2.0) / max(np.mean(np.linalg.norm(p - c, axis=1)), 1e-300)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])

    Tx, Tu = normaliser(xy), normaliser(uv)
    x = (Tx[:2, :2] @ xy.T).T + Tx[:2, 2]
    u = (Tu[:2, :2] @ uv.T).T + Tu[:2, 2]
    n = len(x)
    A = np.zeros((2 * n, 9))
    X = np.column_stack([x, np.ones(n)])
    A[0::2, 0:3] = X
    A[0::2, 6:9] = -u[:, :1] * X
    A[1::2, 3:6] = X
    A[1::2, 6:9] = -u[:, 1:] * X
    H = np.linalg.eigh(A.T @ A)[1][:, 0].reshape(3, 3)
    H = np.linalg.solve(Tu, H @ Tx)
    return np.asarray(H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H, dtype=np.float64)


def zhang_closed_form(homographies: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """K (3, 3) from M >= 3 homographies by the closed form of seed 000 Eq. 6-8.

    Each H_j = K [r1 r2 t] gives h1^T D h1 - h2^T D h2 = 0 and h1^T D h2 = 0 in the six entries
    of D = K^-T K^-1; the 2M x 6 system A_z d = 0 is solved as in Eq. 20-22 and K recovered by
    Cholesky. Raises DegenerateDataError when D is not positive definite.
    """

    def v(H: NDArray[np.float64], i: int, j: int) -> NDArray[np.float64]:
        a, b = H[:, i], H[:, j]
        return np.array(
            [a[0] * b[0], a[0] * b[1] + a[1] * b[0], a[1] * b[1],
             a[2] * b[0] + a[0] * b[2], a[2] * b[1] + a[1] * b[2], a[2] * b[2]]
        )

    rows = []
    for H in homographies:
        H = H / np.linalg.norm(H)
        rows += [v(H, 0, 0) - v(H, 1, 1), v(H, 0, 1)]
    A = np.array(rows)
    d = np.linalg.eigh(A.T @ A)[1][:, 0]
    D = np.array([[d[0], d[1], d[3]], [d[1], d[2], d[4]], [d[3], d[4], d[5]]])
    if D[0, 0] < 0:
        D = -D
    try:
        L = np.linalg.cholesky(D)
    except np.linalg.LinAlgError as exc:
        raise DegenerateDataError("Zhang's closed form is not positive definite") from exc
    K = np.linalg.inv(L.T)
    return K / K[2, 2]


def pose_from_homography(
    K: NDArray[np.float64], H: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """R (3, 3) and t (3,) of T_c_g from K and a view's homography (seed 000 Eq. 9).

    The scale makes r1 a unit vector and puts the target in front of the camera; R is then
    projected onto the nearest rotation by SVD.
    """
    A = np.linalg.solve(K, H)
    lam = 1.0 / np.linalg.norm(A[:, 0])
    if A[2, 2] * lam < 0:
        lam = -lam
    r1, r2, t = lam * A[:, 0], lam * A[:, 1], lam * A[:, 2]
    return nearest_rotation(np.column_stack([r1, r2, np.cross(r1, r2)])), t


def initial_estimate(
    objs: Sequence[NDArray[np.float64]],
    imgs: Sequence[NDArray[np.float64]],
    image_size: tuple[int, int],
) -> tuple[NDArray[np.float64], list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """K (3, 3) and per-view (rvec, tvec) from Zhang's method, distortion ignored (step 1)."""
    w, h = image_size
    s = 2.0 / max(w, h)
    N = np.array([[s, 0, -s * (w - 1) / 2], [0, s, -s * (h - 1) / 2], [0, 0, 1.0]])
    Hs = [homography_dlt(o[:, :2], u) for o, u in zip(objs, imgs, strict=True)]
    try:
        K = np.linalg.solve(N, zhang_closed_form([N @ H for H in Hs]))
        K[0, 1] = 0.0
        if not (K[0, 0] > 0 and K[1, 1] > 0 and 0.2 < K[0, 0] / K[1, 1] < 5):
            raise DegenerateDataError("implausible closed-form focal lengths")
    except DegenerateDataError:
        obj32 = [o.astype(np.float32) for o in objs]
        img32 = [u.astype(np.float32) for u in imgs]
        K = np.asarray(cv2.initCameraMatrix2D(obj32, img32, (w, h)), dtype=np.float64)
    rvecs: list[NDArray[np.float64]] = []
    tvecs: list[NDArray[np.float64]] = []
    for H in Hs:
        R, t = pose_from_homography(K, H)
        rvecs.append(so3.log(R))
        tvecs.append(t)
    return K, rvecs, tvecs
