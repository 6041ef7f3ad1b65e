"""SE(3) helpers: 4x4 homogeneous transforms named destination-first.

`T_a_b` maps points in frame b to frame a: `p_a = T_a_b @ p_b`, so `T_a_b @ T_b_c == T_a_c`.
Transforms are (4, 4) float64 arrays; batches are (N, 4, 4). Rotation vectors are axis * angle
in radians, converted by `geometry.so3.exp` and `log`; quaternions are scalar-last (x, y, z, w)
as scipy gives them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from calbench.errors import InvalidInputError
from calbench.geometry import so3

# |R^T R - I| a rotation may show: five significant digits, as docs/formats.md prints
# matrices, leave up to ~3e-5; a scale or shear error of a tenth of a millimetre per metre fails
ROTATION_TOL = 1e-4
_EYE3 = np.eye(3)
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def check_transform(T: ArrayLike, name: str = "T") -> NDArray[np.float64]:
    """Return `T` as a (4, 4) or (N, 4, 4) float64 array of rigid transforms.

    Raises InvalidInputError naming the problem: the shape, a NaN or infinite entry, a rotation
    block that is not orthonormal (|R^T R - I| beyond ROTATION_TOL, which a matrix written with
    five significant digits passes) or is a reflection (determinant -1), or a last row other
    than 0 0 0 1 (within the same tolerance). For a batch the message gives the first bad index.
    """
    arr = np.asarray(T, dtype=np.float64)
    if arr.shape[-2:] != (4, 4) or arr.ndim not in (2, 3):
        raise InvalidInputError(f"{name} must be a 4x4 transform, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    batch = arr.reshape(-1, 4, 4)
    R = batch[:, :3, :3]
    dev = np.abs(np.swapaxes(R, -1, -2) @ R - _EYE3)
    dev_row = np.abs(batch[:, 3] - _LAST_ROW)
    det = np.linalg.det(R)
    # whole-batch maxima first: the solvers check their input on every call (bench_handeye)
    if dev.max() <= ROTATION_TOL and dev_row.max() <= ROTATION_TOL and det.min() > 0:
        return arr
    off, row = dev.max(axis=(1, 2)), dev_row.max(axis=1)
    i = int(np.argmax((off > ROTATION_TOL) | (det <= 0) | (row > ROTATION_TOL)))
    where = f"{name}[{i}]" if arr.ndim == 3 else name
    if off[i] > ROTATION_TOL:
        detail = f"its rotation is not orthonormal (|R^T R - I| = {off[i]:.3g})"
    elif det[i] <= 0:
        detail = "its rotation is a reflection (determinant -1)"
    else:
        detail = f"its last row is {' '.join(f'{v:g}' for v in batch[i, 3])}, not 0 0 0 1"
    raise InvalidInputError(f"{where} is not a rigid transform: {detail}")


def from_R_t(R: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Build transforms from rotations R (..., 3, 3) and translations t (..., 3) in metres."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def from_rotvec_t(rotvec: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Build transforms from rotation vectors (..., 3) in rad and translations (..., 3) in m."""
    return from_R_t(so3.exp(rotvec), t)


def to_rotvec_t(T: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Split transforms (..., 4, 4) into rotation vectors (..., 3) in rad and translations."""
    T = np.asarray(T, dtype=np.float64)
    return so3.log(T[..., :3, :3]), T[..., :3, 3].copy()


def from_quat_t(quat_xyzw: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Build transforms from scalar-last quaternions (..., 4) and translations (..., 3)."""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    R = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))
    return from_R_t(R, t)


def to_quat_t(T: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Split transforms (..., 4, 4) into scalar-last quaternions (..., 4) and translations."""
    T = np.asarray(T, dtype=np.float64)
    q = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    return q.reshape(T.shape[:-2] + (4,)), T[..., :3, 3].copy()


def invert(T: ArrayLike) -> NDArray[np.float64]:
    """Invert rigid transforms (..., 4, 4) in closed form: T_b_a from T_a_b."""
    T = np.asarray(T, dtype=np.float64)
    R_inv = np.swapaxes(T[..., :3, :3], -1, -2)
    t_inv = -np.einsum("...ij,...j->...i", R_inv, T[..., :3, 3])
    return from_R_t(R_inv, t_inv)


def compose(*Ts: ArrayLike) -> NDArray[np.float64]:
    """Compose transforms left to right: compose(T_a_b, T_b_c) == T_a_c (broadcasts batches)."""
    if not Ts:
        return np.eye(4)
    out = np.asarray(Ts[0], dtype=np.float64)
    for T in Ts[1:]:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def transform_points(T_a_b: ArrayLike, points_b: ArrayLike) -> NDArray[np.float64]:
    """Map points (N, 3) in frame b to frame a with T_a_b (4, 4)."""
    T = np.asarray(T_a_b, dtype=np.float64)
    p = np.asarray(points_b, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def rotation_angle(R: ArrayLike) -> NDArray[np.float64]:
    """Rotation angle in rad of rotation matrices (..., 3, 3), robust near 0 and pi."""
    return np.linalg.norm(so3.log(R), axis=-1)


def nearest_rotation(M: ArrayLike) -> NDArray[np.float64]:
    """The rotation closest to a 3x3 matrix M in the Frobenius norm (SVD, det fixed to +1):
    the projection onto SO(3) of an estimated or averaged rotation."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt

