"""The stereo bundle: joint refinement of T_r_l, the board poses and optionally the intrinsics.

State x = [rotvec_l_r (3), t_l_r (3), (rotvec, t) of T_r_w for each view (6 V), then, when the
intrinsics are free, (fx, fy, cx, cy, dist...) of the left and then the right camera]. The
residual of view v is the projected minus the observed pixels of its target points, first in
the right image (through T_r_w), then in the left (through T_l_r T_r_w), in pixels. The cost is
half the sum of squares, minimised by scipy's trust-region least squares (trf with LSMR) with
the analytic Jacobian (`cv2.projectPoints` derivatives chained through `cv2.composeRT`), held
sparse: each view's rows touch only the rig, its own pose and the intrinsics. The covariance of
x is sigma^2 (J^T J)^-1 with sigma^2 = 2 cost / (m - n); its rig block is then carried over to
(rotvec, t) of T_r_l.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix

from calbench.errors import DegenerateDataError, SolverError
from calbench.geometry.se3 import from_rotvec_t, invert, to_rotvec_t
from calbench.vision.camera import CameraModel


@dataclass(frozen=True)
class BundleResult:
    """Refined rig: cameras, T_r_l (4, 4), T_r_w per view; residuals per view (N_v, 2, 2) as
    [point, camera (0 right, 1 left), xy] in pixels; cov (n, n) of the state; sigma_px the
    per-axis noise estimate; n_intrinsics per camera (0 when held fixed). The first six
    rows and columns of cov are those of (rotvec, t) of T_r_l."""

    camera_l: CameraModel
    camera_r: CameraModel
    T_r_l: NDArray[np.float64]
    T_r_w: tuple[NDArray[np.float64], ...]
    residuals: tuple[NDArray[np.float64], ...]
    cov: NDArray[np.float64]
    sigma_px: float
    n_intrinsics: int


def intrinsics_vector(camera: CameraModel) -> NDArray[np.float64]:
    """(fx, fy, cx, cy, dist...) of a camera, the bundle's intrinsic parameters."""
    return np.concatenate([[camera.fx, camera.fy, camera.cx, camera.cy], camera.dist])


def camera_from_vector(camera: CameraModel, p: NDArray[np.float64]) -> CameraModel:
    """The camera with intrinsics (fx, fy, cx, cy, dist...) taken from p."""
    K = np.array([[p[0], 0.0, p[2]], [0.0, p[1], p[3]], [0.0, 0.0, 1.0]])
    return replace(camera, K=K, dist=np.asarray(p[4:], dtype=np.float64).copy())


def _view_rows(obj, rv_w, t_w, rv_lr, t_lr, cam_l, cam_r):
    """Predicted pixels (4N,) of one view, right then left, and their analytic Jacobian blocks.

    Returns (pred, J_rig (4N, 6), J_pose (4N, 6), J_intr_l (2N, k), J_intr_r (2N, k)).
    """
    uv_r, jr = cv2.projectPoints(obj, rv_w, t_w, cam_r.K, cam_r.dist)
    c = cv2.composeRT(rv_w, t_w, rv_lr, t_lr)
    rv_lw, t_lw = c[0], c[1]
    uv_l, jl = cv2.projectPoints(obj, rv_lw, t_lw, cam_l.K, cam_l.dist)
    d_lw_d_w = np.block([[c[2], c[3]], [c[6], c[7]]])  # d(rv_lw, t_lw) / d(rv_w, t_w)
    d_lw_d_lr = np.block([[c[4], c[5]], [c[8], c[9]]])  # d(rv_lw, t_lw) / d(rv_lr, t_lr)
    N = len(obj)
    J_rig = np.zeros((4 * N, 6))
    J_rig[2 * N :] = jl[:, :6] @ d_lw_d_lr
    J_pose = np.vstack([jr[:, :6], jl[:, :6] @ d_lw_d_w])
    pred = np.concatenate([uv_r.ravel(), uv_l.ravel()])
    return pred, J_rig, J_pose, jl[:, 6:], jr[:, 6:]


def _pattern(sizes: Sequence[int], n_intr: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Row and column indices of the Jacobian's nonzero blocks, in the order `evaluate` fills
    them: per view the left rows of the rig block, the pose block, then the intrinsics."""
    V = len(sizes)
    base = 6 + 6 * V
    rows, cols = [], []

    def block(r0: int, nr: int, c0: int, nc: int) -> None:
        r, c = np.meshgrid(np.arange(r0, r0 + nr), np.arange(c0, c0 + nc), indexing="ij")
        rows.append(r.ravel())
        cols.append(c.ravel())

    row = 0
    for v, N in enumerate(sizes):
        block(row + 2 * N, 2 * N, 0, 6)
        block(row, 4 * N, 6 + 6 * v, 6)
        if n_intr:
            block(row + 2 * N, 2 * N, base, n_intr)
            block(row, 2 * N, base + n_intr, n_intr)
        row += 4 * N
    return np.concatenate(rows), np.concatenate(cols)


def _inversion_jacobian(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """d(rotvec, t of inv(T)) / d(rotvec, t of T) at p (6,), by central differences."""

    def inv(q: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate(to_rotvec_t(invert(from_rotvec_t(q[:3], q[3:]))))

    h = 1e-7
    return np.column_stack([(inv(p + h * e) - inv(p - h * e)) / (2 * h) for e in np.eye(6)])


def refine_stereo(
    obj: Sequence[NDArray[np.float64]],
    uv_l: Sequence[NDArray[np.float64]],
    uv_r: Sequence[NDArray[np.float64]],
    camera_l: CameraModel,
    camera_r: CameraModel,
    T_r_l: NDArray[np.float64],
    T_r_w: Sequence[NDArray[np.float64]],
    *,
    refine_intrinsics: bool = False,
) -> BundleResult:
    """Minimise the two-image reprojection error over the rig, the boards (and intrinsics).

    obj: per view (N_v, 3) target points, metres; uv_l, uv_r: per view (N_v, 2) distorted
    pixels; T_r_l, T_r_w: starting transforms (4, 4). Raises SolverError if the solver fails.
    """
    V = len(obj)
    n_intr = len(intrinsics_vector(camera_l)) if refine_intrinsics else 0
    if refine_intrinsics and len(intrinsics_vector(camera_r)) != n_intr:
        raise DegenerateDataError("both cameras need the same distortion model to refine them")
    # the state holds T_l_r, which enters the left projections directly
    rv, t = to_rotvec_t(invert(T_r_l))
    blocks = [rv, t] + [np.concatenate(to_rotvec_t(T)) for T in T_r_w]
    if n_intr:
        blocks += [intrinsics_vector(camera_l), intrinsics_vector(camera_r)]
    x0 = np.concatenate(blocks)
    observed = np.concatenate(
        [np.concatenate([b.ravel(), a.ravel()]) for a, b in zip(uv_l, uv_r, strict=True)]
    )
    m, n = len(observed), len(x0)
    base = 6 + 6 * V

    def cameras(x: NDArray[np.float64]) -> tuple[CameraModel, CameraModel]:
        if not n_intr:
            return camera_l, camera_r
        return (
            camera_from_vector(camera_l, x[base : base + n_intr]),
            camera_from_vector(camera_r, x[base + n_intr :]),
        )

    rows, cols = _pattern([len(o) for o in obj], n_intr)

    def evaluate(x: NDArray[np.float64]):
        cam_l, cam_r = cameras(x)
        pred, blocks = [], []
        for v, o in enumerate(obj):
            p = x[6 + 6 * v : 12 + 6 * v]
            out = _view_rows(o, p[:3], p[3:], x[:3], x[3:6], cam_l, cam_r)
            pred.append(out[0])
            blocks += [out[1][2 * len(o) :].ravel(), out[2].ravel()]
            if n_intr:
                blocks += [out[3].ravel(), out[4].ravel()]
        J = coo_matrix((np.concatenate(blocks), (rows, cols)), shape=(m, n)).tocsr()
        return np.concatenate(pred) - observed, J

    cache: dict[bytes, tuple] = {}

    def cached(x: NDArray[np.float64]):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = evaluate(x)
        return cache[key]

    try:
        res = least_squares(
            lambda x: cached(x)[0],
            x0,
            jac=lambda x: cached(x)[1],
            method="trf",
            tr_solver="lsmr",
            x_scale="jac",
            xtol=1e-10,
            ftol=1e-10,
            gtol=1e-10,
            max_nfev=400,
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"the stereo bundle failed: {exc}") from exc
    if not np.all(np.isfinite(res.x)):
        raise SolverError("the stereo bundle diverged (non-finite parameters)")
    J = res.jac.toarray()
    sigma2 = float(2.0 * res.cost / max(m - n, 1))
    cov = sigma2 * np.linalg.pinv(J.T @ J)
    T_lr = from_rotvec_t(res.x[:3], res.x[3:6])
    # report the rig as T_r_l: propagate the covariance through the inversion
    G = _inversion_jacobian(res.x[:6])
    cov[:, :6] = cov[:, :6] @ G.T
    cov[:6, :] = G @ cov[:6, :]
    cam_l, cam_r = cameras(res.x)
    poses = from_rotvec_t(res.x[6:base].reshape(V, 6)[:, :3], res.x[6:base].reshape(V, 6)[:, 3:])
    residuals, row = [], 0
    for o in obj:
        N = len(o)
        residuals.append(res.fun[row : row + 4 * N].reshape(2, N, 2).transpose(1, 0, 2))
        row += 4 * N
    return BundleResult(
        camera_l=cam_l,
        camera_r=cam_r,
        T_r_l=invert(T_lr),
        T_r_w=tuple(poses),
        residuals=tuple(residuals),
        cov=cov,
        sigma_px=float(np.sqrt(sigma2)),
        n_intrinsics=n_intr,
    )
