"""Fits of a transform to points known in two frames: rigid (SVD) and the seed's linear fit.

Given points p_src (N, 3) and their images p_dst (N, 3), `fit_rigid` finds the rotation R,
translation t (and optionally a scale s) minimising sum_i w_i |p_dst_i - (s R p_src_i + t)|^2
in closed form (Kabsch/Umeyama: SVD of the weighted cross-covariance, with the sign fix that
keeps det R = +1). This is the maximum-likelihood rigid fit under isotropic Gaussian noise, and
it needs only 3 non-collinear points: a single planar grid is enough.

`fit_affine_linear` is the integration calibration of seed 000 Eq. 16-17 as printed: the 12
entries of [R | t] as free unknowns of a linear system A_T t = b_t solved by least squares
(Eq. 23). It does not enforce a rotation, and on coplanar points A_T has rank 9 of 12 (the
column of R along the plane normal is unobserved), so it raises DegenerateDataError there and
points to `fit_rigid`. It is kept to compare with the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import cast

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import from_R_t

_I3 = np.eye(3)


@dataclass(frozen=True, eq=False)
class RigidFit:
    """A fitted similarity/rigid transform p_dst = scale * R @ p_src + t.

    T_dst_src: (4, 4) with the rotation R (scale not included) and t in metres; scale: 1.0
    unless fitted; residuals: (N,) metres, |p_dst - fitted|; rms: metres (weighted);
    cov: (6, 6) covariance of (rotation vector of a left perturbation of R in rad, t in m)
    from the residual variance (seed-free evidence of how well the data determine the fit),
    formed on first access from the fit's 3x3 moments (the private fields).
    """

    T_dst_src: NDArray[np.float64]
    scale: float
    residuals: NDArray[np.float64]
    rms: float
    _mean_src: NDArray[np.float64] = field(repr=False)
    _cov_src: NDArray[np.float64] = field(repr=False)
    _weight_sum: float = field(repr=False)
    _sigma2: float = field(repr=False)

    @cached_property
    def cov(self) -> NDArray[np.float64]:
        """sigma^2 (J^T W J)^-1 of the residual p_dst - exp([dphi]) R p_src - t - dt, (6, 6).

        Per point J = [skew(x), -I] with x = s R p_src. With m the weighted mean of x, the
        Schur complement of the translation block is W (tr(Cx) I - Cx), Cx = s^2 R C R^T the
        weighted covariance of x, so the inverse is in closed form from 3x3 blocks:
        [[P, -P K], [K P, I / W - K P K]] with P its inverse and K = skew(m).
        """
        R, s, W = self.T_dst_src[:3, :3], self.scale, self._weight_sum
        C = self._cov_src
        # a 3x3 inverse through OpenCV: numpy's call overhead is 5x the arithmetic here
        _, P_src = cv2.invert((W * s * s) * (C.trace() * _I3 - C))
        P = R @ P_src @ R.T
        mx, my, mz = (s * R @ self._mean_src).tolist()
        K = np.array([[0.0, -mz, my], [mz, 0.0, -mx], [-my, mx, 0.0]])
        PK = P @ K
        cov = np.empty((6, 6))
        cov[:3, :3] = P
        cov[:3, 3:] = -PK
        cov[3:, :3] = -PK.T
        cov[3:, 3:] = np.eye(3) / W - K @ PK
        return self._sigma2 * cov

    @property
    def std_rotation(self) -> float:
        """RMS over the three axes of the rotation std, rad."""
        return float(np.sqrt(np.trace(self.cov[:3, :3]) / 3.0))

    @property
    def std_translation(self) -> float:
        """RMS over the three axes of the translation std, metres."""
        return float(np.sqrt(np.trace(self.cov[3:, 3:]) / 3.0))


@dataclass(frozen=True, eq=False)
class LinearFit:
    """The unconstrained 12-parameter fit of seed 000 Eq. 17.

    T_dst_src: (4, 4) whose 3x3 block M is the raw least-squares matrix (not a rotation);
    rank: numerical rank of A_T (12 when the points span 3D); orthogonality_error:
    |M^T M - I|_F; det: det M; residuals: (N,) metres; rms: metres.
    """

    T_dst_src: NDArray[np.float64]
    rank: int
    orthogonality_error: float
    det: float
    residuals: NDArray[np.float64]
    rms: float


def _check_pairs(
    points_src: ArrayLike, points_dst: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Both arrays as (N, 3) float64 of the same shape; finiteness is `_check_finite`'s."""
    src = np.asarray(points_src, dtype=np.float64)
    dst = np.asarray(points_dst, dtype=np.float64)
    for name, arr in (("points_src", src), ("points_dst", dst)):
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise InvalidInputError(f"{name} must have shape (N, 3) metres, got {arr.shape}")
    if src.shape != dst.shape:
        raise InvalidInputError(
            f"points_src and points_dst must pair up, got {src.shape} and {dst.shape}"
        )
    return src, dst


def _check_finite(src: NDArray[np.float64], dst: NDArray[np.float64]) -> None:
    for name, arr in (("points_src", src), ("points_dst", dst)):
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} contains NaN or inf")


def _check_weights(weights: ArrayLike, n: int) -> NDArray[np.float64]:
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise InvalidInputError(f"weights must have shape ({n},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InvalidInputError("weights must be finite and non-negative")
    return w


def _spread(centred: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Singular values (3,) of the weighted, centred points: RMS extent along each axis."""
    C = (centred * (w / w.sum())[:, None]).T @ centred
    return np.sqrt(np.clip(np.linalg.eigvalsh(C)[::-1], 0.0, None))


def fit_rigid(
    points_src: ArrayLike,
    points_dst: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    with_scale: bool = False,
) -> RigidFit:
    """Fit p_dst = s R p_src + t to paired points by weighted Kabsch/Umeyama.

    points_src, points_dst: (N, 3) metres in frames src and dst; weights: (N,) >= 0 (e.g.
    inverse variances), default all 1; with_scale: also fit an isotropic scale s (Umeyama),
    else s = 1. Returns T_dst_src, so that `transform_points(T_dst_src, p_src)` ~ p_dst. This
    solves seed 000 Eq. 16 with R constrained to a rotation. Raises InvalidInputError for
    mismatched shapes or NaN, DegenerateDataError for fewer than 3 weighted, non-collinear
    points.
    """
    src, dst = _check_pairs(points_src, points_dst)
    n = len(src)
    w = None if weights is None else _check_weights(weights, n)
    n_used = n if w is None else int(np.count_nonzero(w))
    if n_used < 3:
        raise DegenerateDataError(
            f"a rigid fit needs at least 3 points with positive weight, got {n_used}"
        )
    w_sum = float(n) if w is None else float(w.sum())
    wn = np.full(n, 1.0 / n) if w is None else w / w_sum
    # src and dst side by side: one mean, one centring, and one (6, 6) product that holds
    # both the source covariance C and the cross-covariance H
    X = np.concatenate((src, dst), axis=1)
    if not np.isfinite(X).all():
        _check_finite(src, dst)
    mu = wn @ X
    Xc = X - mu
    M = (Xc.T * wn) @ Xc
    C = M[:3, :3]
    trace_C = _require_not_collinear(C)
    R, trace_DS = _nearest_rotation(M[3:, :3])
    scale = trace_DS / trace_C if with_scale else 1.0
    t = mu[3:] - scale * R @ mu[:3]
    # residual = (dst - mu_dst) - s R (src - mu_src), as one product of the centred pairs
    r = Xc @ np.concatenate((R.T * -scale, _I3))
    r2 = np.einsum("ni,ni->n", r, r)
    mse = float(wn @ r2)
    dof = max(3 * n_used - 6 - int(with_scale), 1)
    return RigidFit(from_R_t(R, t), scale, np.sqrt(r2), math.sqrt(mse),
                    mu[:3], C, w_sum, w_sum * mse / dof)


def _nearest_rotation(H: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """The rotation R maximising tr(R^T H) for a (3, 3) H, and that maximum tr(D S).

    Umeyama (1991): H = U S V^T, R = U D V^T with D = diag(1, 1, det(U V^T)), which
    reflects the weakest axis rather than return a mirror. OpenCV's SVD is used because
    numpy's costs five times more for one 3x3 (call overhead, not arithmetic).
    """
    S, U, Vt = cv2.SVDecomp(H)
    R = cast(NDArray[np.float64], U @ Vt)
    (s1,), (s2,), (s3,) = S.tolist()
    if _det3(R) < 0:
        U[:, 2] = -U[:, 2]
        R = cast(NDArray[np.float64], U @ Vt)
        s3 = -s3
    return R, s1 + s2 + s3


def _require_not_collinear(C: NDArray[np.float64]) -> float:
    """tr C, or raise unless the second eigenvalue of the (3, 3) point covariance C is clear of 0.

    lambda1 lambda2 ~ the sum of the principal 2x2 minors and lambda1 ~ the trace, so no
    eigen-solver is needed in this hot path.
    """
    (a, b, c), (_, d, e), (_, _, f) = C.tolist()
    tr = a + d + f
    minors = a * d + a * f + d * f - b * b - c * c - e * e
    if minors <= (1e-6 * tr) ** 2 or tr <= 0:
        raise DegenerateDataError(
            "the source points are collinear (or coincident): a rotation about their line is "
            "undetermined; use at least 3 points not on one line"
        )
    return tr


def _det3(M: NDArray[np.float64]) -> float:
    """det of a 3x3 in plain floats (np.linalg.det costs more than the whole rest here)."""
    (a, b, c), (d, e, f), (g, h, i) = M.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def fit_affine_linear(
    points_src: ArrayLike, points_dst: ArrayLike, *, planarity_tol: float = 1e-3
) -> LinearFit:
    """The seed's linear integration fit, seed 000 Eq. 16-17 solved by Eq. 23.

    points_src, points_dst: (N, 3) metres. The 12 unknowns (the columns r1, r2, r3 of R and t)
    are free; A_T (3N x 12) is block-diagonal in the three output coordinates, so the least
    squares splits into three solves of [p_src 1] (N x 4). The rank is 12 only if the source
    points span 3D: when their RMS distance to the best plane is below planarity_tol times
    their RMS extent, A_T has rank 9 and this raises DegenerateDataError (use `fit_rigid`,
    which is well determined by planar points).
    """
    src, dst = _check_pairs(points_src, points_dst)
    _check_finite(src, dst)
    if len(src) < 4:
        raise DegenerateDataError(
            f"the 12-parameter linear fit needs at least 4 non-coplanar points, got {len(src)}"
        )
    spread = _spread(src - src.mean(axis=0), np.ones(len(src)))
    rank = 3 * (1 + int(np.sum(spread > planarity_tol * spread[0])))
    if rank < 12:
        raise DegenerateDataError(
            f"the linear 12-parameter fit (seed 000 Eq. 17) is rank-deficient ({rank} of 12): "
            f"the source points lie in one plane (RMS thickness {spread[2] * 1e3:.3g} mm, RMS "
            f"extent {spread[0] * 1e3:.3g} mm), so the rotation column along the plane "
            "normal is unobserved; use fit_rigid, or add points off the plane"
        )
    A = np.column_stack([src, np.ones(len(src))])
    sol, *_ = np.linalg.lstsq(A, dst, rcond=None)
    M, t = sol[:3].T, sol[3]
    fitted = src @ M.T + t
    residuals = np.linalg.norm(dst - fitted, axis=1)
    return LinearFit(
        T_dst_src=from_R_t(M, t),
        rank=rank,
        orthogonality_error=float(np.linalg.norm(M.T @ M - np.eye(3))),
        det=float(np.linalg.det(M)),
        residuals=residuals,
        rms=float(np.sqrt(np.mean(residuals**2))),
    )
