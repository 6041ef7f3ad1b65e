"""SO(3) maps: skew (hat), Exp, Log and the right Jacobians of rotation vectors.

Rotation vectors are axis * angle in rad. Written for small batches called many times (the
hand-eye and kinematic least-squares residuals and Jacobians, the stereo bundle's start): plain
numpy without scipy's per-call overhead, which `bench/bench_handeye.py` shows is a large share
of a 20-pair refinement. `geometry.se3` builds and splits whole transforms on top of these.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

_HAT_BASIS = np.array(
    [[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]],
    dtype=np.float64,
)


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Skew-symmetric matrices (..., 3, 3) of vectors (..., 3): skew(a) @ b == cross(a, b).

    The hat map of so(3). One matrix product rather than six element writes: the solvers'
    inner loops call it on every residual evaluation.
    """
    v = np.asarray(v, dtype=np.float64)
    return (v @ _HAT_BASIS).reshape(v.shape[:-1] + (3, 3))


def jr_inv(phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse right Jacobian of SO(3) at rotation vectors phi (N, 3): (N, 3, 3)."""
    th = np.sqrt(np.einsum("ni,ni->n", phi, phi))
    ths = np.maximum(th, 1e-6)
    c2 = np.where(th < 1e-6, 1 / 12, 1 / ths**2 - (1 + np.cos(ths)) / (2 * ths * np.sin(ths)))
    S = skew(phi)
    return np.eye(3) + 0.5 * S + c2[:, None, None] * (S @ S)


def jr(phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Right Jacobian of SO(3) at one rotation vector phi (3,): (3, 3)."""
    th = math.sqrt(float(phi @ phi))
    S = skew(phi)
    if th < 1e-6:
        return np.eye(3) - 0.5 * S
    return np.eye(3) - (1 - math.cos(th)) / th**2 * S + (th - math.sin(th)) / th**3 * (S @ S)


def exp(phi: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) in rad.

    The one rotation-vector-to-matrix path. One vector by Rodrigues' formula in scalar math
    (6 us; scipy takes 11): the hand-eye and kinematic solvers call it on every evaluation
    (`bench/bench_handeye.py`, `bench/bench_kinematic.py`). A batch through scipy, which beats
    a numpy Rodrigues from a few vectors on (10 us for 40, numpy 19).
    """
    phi = np.asarray(phi, dtype=np.float64)
    if phi.shape != (3,):
        R = Rotation.from_rotvec(phi.reshape(-1, 3)).as_matrix()
        return R.reshape(phi.shape[:-1] + (3, 3))
    th = math.sqrt(float(phi @ phi))
    S = skew(phi)
    if th < 1e-8:
        return np.eye(3) + S
    return np.eye(3) + math.sin(th) / th * S + (1 - math.cos(th)) / th**2 * (S @ S)


def log(R: ArrayLike) -> NDArray[np.float64]:
    """Rotation vectors (..., 3) in rad of rotation matrices (..., 3, 3).

    The one matrix-to-rotation-vector path: the angle from the trace, the axis from the
    antisymmetric part, in numpy (22 us for 20 rotations, scipy 79; the hand-eye residual
    calls it on every evaluation, `bench/bench_handeye.py`); scipy within 1e-3 rad of pi, where
    the antisymmetric part vanishes.
    """
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    c = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    th = np.arccos(c)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    s = np.sin(th)
    small = th < 1e-6
    f = np.where(small, 0.5 + th**2 / 12, th / (2 * np.where(small, 1.0, s)))
    phi = f[:, None] * v
    near_pi = th > np.pi - 1e-3
    if np.any(near_pi):
        phi[near_pi] = Rotation.from_matrix(R[near_pi]).as_rotvec()
    return phi.reshape(shape + (3,))
