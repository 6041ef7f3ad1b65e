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

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import from_R_t


@dataclass(frozen=True, eq=False)
class RigidFit:
    """A fitted similarity/rigid transform p_dst = scale * R @ p_src + t.

    T_dst_src: (4, 4) with the rotation R (scale not included) and t in metres; scale: 1.0
    unless fitted; residuals: (N,) metres, |p_dst - fitted|; rms: metres;
    cov: (6, 6) covariance of (rotation vector of a left perturbation of R in rad, t in m)
    from the residual variance (seed-free evidence of how well the data determine the fit).
    """

    T_dst_src: NDArray[np.float64]
    scale: float
    residuals: NDArray[np.float64]
    rms: float
    cov: NDArray[np.float64]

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
    src = np.asarray(points_src, dtype=np.float64)
    dst = np.asarray(points_dst, dtype=np.float64)
    for name, arr in (("points_src", src), ("points_dst", dst)):
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise InvalidInputError(f"{name} must have shape (N, 3) metres, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} contains NaN or inf")
    if src.shape != dst.shape:
        raise InvalidInputError(
            f"points_src and points_dst must pair up, got {src.shape} and {dst.shape}"
        )
    return src, dst


def _check_weights(weights: ArrayLike | None, n: int) -> NDArray[np.float64]:
    if weights is None:
        return np.ones(n)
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
    w = _check_weights(weights, len(src))
    if np.count_nonzero(w) < 3:
        raise DegenerateDataError(
            f"a rigid fit needs at least 3 points with positive weight, got {np.count_nonzero(w)}"
        )
    wn = w / w.sum()
    mu_src, mu_dst = wn @ src, wn @ dst
    cs, cd = src - mu_src, dst - mu_dst
    C = (cs * wn[:, None]).T @ cs
    # collinear <=> the second eigenvalue of C vanishes: lambda1 lambda2 ~ the sum of the
    # principal 2x2 minors, lambda1 ~ trace (no eigen-solver in this hot path)
    tr = float(np.trace(C))
    minors = 0.5 * (tr**2 - float(np.sum(C * C)))
    if minors <= (1e-6 * tr) ** 2 or tr <= 0:
        raise DegenerateDataError(
            "the source points are collinear (or coincident): a rotation about their line is "
            "undetermined; use at least 3 points not on one line"
        )
    H = (cd * wn[:, None]).T @ cs
    U, S, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    D = np.diag([1.0, 1.0, d])
    R = U @ D @ Vt
    scale = float(np.trace(np.diag(S) @ D) / (wn @ np.sum(cs**2, axis=1))) if with_scale else 1.0
    t = mu_dst - scale * R @ mu_src
    fitted = scale * src @ R.T + t
    residuals = np.linalg.norm(dst - fitted, axis=1)
    dof = max(3 * int(np.count_nonzero(w)) - 6 - int(with_scale), 1)
    sigma2 = float(w @ residuals**2) / dof
    cov = _rigid_covariance(scale * src @ R.T, w, sigma2)
    rms = float(np.sqrt(wn @ residuals**2))
    return RigidFit(from_R_t(R, t), scale, residuals, rms, cov)


def _rigid_covariance(
    rotated_src: NDArray[np.float64], w: NDArray[np.float64], sigma2: float
) -> NDArray[np.float64]:
    """sigma^2 (J^T W J)^-1 of the residual p_dst - exp([dphi]) R p_src - t - dt, (6, 6).

    Per point J = [skew(x), -I] with x = R p_src, so J^T J = [[|x|^2 I - x x^T, skew(x)],
    [skew(x)^T, I]]; the sums are formed directly.
    """
    x = rotated_src
    wx = w @ x
    S = np.array([[0.0, -wx[2], wx[1]], [wx[2], 0.0, -wx[0]], [-wx[1], wx[0], 0.0]])
    JtWJ = np.empty((6, 6))
    JtWJ[:3, :3] = -(x * w[:, None]).T @ x
    JtWJ[:3, :3].flat[::4] += float(w @ np.einsum("ni,ni->n", x, x))
    JtWJ[:3, 3:] = S
    JtWJ[3:, :3] = S.T
    JtWJ[3:, 3:] = np.eye(3) * float(w.sum())
    return sigma2 * np.linalg.inv(JtWJ)  # type: ignore[return-value]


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
