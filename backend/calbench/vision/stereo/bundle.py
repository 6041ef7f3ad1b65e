"""The stereo bundle: joint refinement of T_r_l, the board poses and optionally the intrinsics.

State: the rig block a = [rotvec_l_r (3), t_l_r (3), and, when the intrinsics are free,
(fx, fy, cx, cy, dist...) of the left and then the right camera], and per view the pose block
b_v = (rotvec, t) of T_r_g. The residual of view v is the projected minus the observed pixels
of its target points, first in the right image (through T_r_g), then in the left (through
T_l_r T_r_g), in pixels; derivatives are `cv2.projectPoints`' analytic ones chained through
`cv2.composeRT`. Each view's rows touch only a and its own b_v, so Levenberg-Marquardt solves
the normal equations through the Schur complement on a (the pose blocks are eliminated view by
view, `vision._schur_lm`), as in `vision.intrinsics.bundle`. The covariance
of a is sigma^2 S^-1 (S the undamped Schur complement, i.e. the a block of (J^T J)^-1) with
sigma^2 = |r|^2 / (m - n); its rig part is then carried over to (rotvec, t) of T_r_l.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.errors import DegenerateDataError, SolverError
from calbench.geometry.se3 import from_rotvec_t, invert, to_rotvec_t
from calbench.vision._schur_lm import (
    NormalEquations,
    schur_complement,
    schur_levenberg_marquardt,
    total_cost,
)
from calbench.vision.camera import CameraModel


@dataclass(frozen=True)
class BundleResult:
    """Refined rig: cameras, T_r_l (4, 4), T_r_g per view; residuals per view (N_v, 2, 2) as
    [point, camera (0 right, 1 left), xy] in pixels; cov (6 + 2 n_intrinsics, square) of the
    rig block: (rotvec, t) of T_r_l, then the left and the right intrinsics when refined;
    sigma_px the per-axis noise estimate; n_intrinsics per camera (0 when held fixed)."""

    camera_l: CameraModel
    camera_r: CameraModel
    T_r_l: NDArray[np.float64]
    T_r_g: tuple[NDArray[np.float64], ...]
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


@dataclass(frozen=True)
class _Problem:
    """The fixed data: per view target points; observed pixels (V, 4 max N_v), per view right
    then left, zero-padded; the cameras the intrinsics start from; the number of intrinsics per
    camera (or 0)."""

    obj: tuple[NDArray[np.float64], ...]
    observed: NDArray[np.float64]
    camera_l: CameraModel
    camera_r: CameraModel
    n_intr: int

    def cameras(self, a: NDArray[np.float64]) -> tuple[CameraModel, CameraModel]:
        k = self.n_intr
        if not k:
            return self.camera_l, self.camera_r
        return (
            camera_from_vector(self.camera_l, a[6 : 6 + k]),
            camera_from_vector(self.camera_r, a[6 + k :]),
        )


def _padded_observations(uv_l, uv_r) -> NDArray[np.float64]:
    rows = 4 * max(len(a) for a in uv_l)
    out = np.zeros((len(uv_l), rows))
    for v, (a, b) in enumerate(zip(uv_l, uv_r, strict=True)):
        out[v, : 4 * len(a)] = np.concatenate([np.ravel(b), np.ravel(a)])
    return out


def _linearise(pb: _Problem, a: NDArray[np.float64], b: NDArray[np.float64]):
    """Per-view residuals (4N_v,) at (a, b (V, 6)) and the NormalEquations there."""
    cam_l, cam_r = pb.cameras(a)
    k = pb.n_intr
    na = 6 + 2 * k
    V, rows = len(pb.obj), 4 * max(len(o) for o in pb.obj)
    # per view one Jacobian [rig and intrinsics | pose], zero-padded to the same rows
    J = np.zeros((V, rows, na + 6))
    R = np.zeros((V, rows))
    d = np.empty((6, 12))  # d(rv_lw, t_lw) / d(rv_w, t_w, rv_lr, t_lr)
    for v, o in enumerate(pb.obj):
        n = 2 * len(o)
        uv_r, jr = cv2.projectPoints(o, b[v, :3], b[v, 3:], cam_r.K, cam_r.dist)
        c = cv2.composeRT(b[v, :3], b[v, 3:], a[:3], a[3:6])
        uv_l, jl = cv2.projectPoints(o, c[0], c[1], cam_l.K, cam_l.dist)
        d[:3, :3], d[:3, 3:6], d[:3, 6:9], d[:3, 9:] = c[2], c[3], c[4], c[5]
        d[3:, :3], d[3:, 3:6], d[3:, 6:9], d[3:, 9:] = c[6], c[7], c[8], c[9]
        R[v, :n] = uv_r.ravel()
        R[v, n : 2 * n] = uv_l.ravel()
        J[v, :n, na:] = jr[:, :6]
        chained = jl[:, :6] @ d
        J[v, n : 2 * n, na:] = chained[:, :6]
        J[v, n : 2 * n, :6] = chained[:, 6:]
        if k:
            J[v, n : 2 * n, 6 : 6 + k] = jl[:, 6:]
            J[v, :n, 6 + k : na] = jr[:, 6:]
    R -= pb.observed
    JT = J.transpose(0, 2, 1)
    G = JT @ J  # per view [[U_v, W_v], [W_v^T, V_v]]
    g = (JT @ R[:, :, None])[:, :, 0]
    ne = NormalEquations(
        U=G[:, :na, :na].sum(axis=0),
        g_a=g[:, :na].sum(axis=0),
        V=G[:, na:, na:],
        W=G[:, :na, na:],
        g_b=g[:, na:],
    )
    return [R[v, : 4 * len(o)] for v, o in enumerate(pb.obj)], ne


def _levenberg_marquardt(pb: _Problem, a, b, max_iterations: int = 100):
    """Minimise the squared residuals from (a, b); returns (a, b, residuals, NormalEquations).

    Stops when the step would lower the cost by less than 1e-12 of it (predicted from the
    linearisation, -g^T d, so the converged state is not evaluated twice) or cannot lower it.
    """
    # Marquardt damping from almost Gauss-Newton: the linear start is close enough that
    # undamped steps converge in two or three; a failing step raises it tenfold
    (a, b), res, ne, _ = schur_levenberg_marquardt(
        lambda s: _linearise(pb, *s),
        lambda s, da, db: (s[0] + da, s[1] + db),
        (a, b),
        lam0=1e-6,
        max_iterations=max_iterations,
        stop="predicted",
        tol=1e-12,
    )
    return a, b, res, ne


def _inversion_jacobian(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """d(rotvec, t of inv(T)) / d(rotvec, t of T) at p (6,): inv(T) has rotvec -r and
    translation -R(r)^T t, differentiated through `cv2.Rodrigues`' Jacobian."""
    R, dR = cv2.Rodrigues(p[:3])  # dR (3, 9): row k is dR/dr_k, row-major
    G = np.zeros((6, 6))
    G[:3, :3] = -np.eye(3)
    G[3:, :3] = -(dR.reshape(3, 3, 3).transpose(0, 2, 1) @ p[3:]).T
    G[3:, 3:] = -R.T
    return G


def refine_stereo(
    obj: Sequence[NDArray[np.float64]],
    uv_l: Sequence[NDArray[np.float64]],
    uv_r: Sequence[NDArray[np.float64]],
    camera_l: CameraModel,
    camera_r: CameraModel,
    T_r_l: NDArray[np.float64],
    T_r_g: Sequence[NDArray[np.float64]],
    *,
    refine_intrinsics: bool = False,
) -> BundleResult:
    """Minimise the two-image reprojection error over the rig, the boards (and intrinsics).

    obj: per view (N_v, 3) target points, metres; uv_l, uv_r: per view (N_v, 2) distorted
    pixels; T_r_l, T_r_g: starting transforms (4, 4). Raises SolverError if the solver fails.
    """
    n_intr = len(intrinsics_vector(camera_l)) if refine_intrinsics else 0
    if refine_intrinsics and len(intrinsics_vector(camera_r)) != n_intr:
        raise DegenerateDataError("both cameras need the same distortion model to refine them")
    pb = _Problem(
        obj=tuple(np.ascontiguousarray(o, dtype=np.float64) for o in obj),
        observed=_padded_observations(uv_l, uv_r),
        camera_l=camera_l,
        camera_r=camera_r,
        n_intr=n_intr,
    )
    # the state holds T_l_r, which enters the left projections directly
    a0 = [np.concatenate(to_rotvec_t(invert(T_r_l)))]
    if n_intr:
        a0 += [intrinsics_vector(camera_l), intrinsics_vector(camera_r)]
    b0 = np.concatenate(to_rotvec_t(np.asarray(T_r_g)), axis=1)
    try:
        a, b, res, ne = _levenberg_marquardt(pb, np.concatenate(a0), b0)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise SolverError("the stereo bundle diverged (non-finite parameters)")
        m, n = sum(len(r) for r in res), len(a) + b.size
        sigma2 = total_cost(res) / max(m - n, 1)
        cov = sigma2 * np.linalg.pinv(schur_complement(ne, 0.0)[0])
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"the stereo bundle failed: {exc}") from exc
    # report the rig as T_r_l: propagate the covariance through the inversion
    G = _inversion_jacobian(a[:6])
    cov[:, :6] = cov[:, :6] @ G.T
    cov[:6, :] = G @ cov[:6, :]
    cam_l, cam_r = pb.cameras(a)
    residuals = tuple(r.reshape(2, -1, 2).transpose(1, 0, 2) for r in res)
    return BundleResult(
        camera_l=cam_l,
        camera_r=cam_r,
        T_r_l=invert(from_rotvec_t(a[:3], a[3:6])),
        T_r_g=tuple(from_rotvec_t(b[:, :3], b[:, 3:])),
        residuals=residuals,
        cov=cov,
        sigma_px=float(np.sqrt(sigma2)),
        n_intrinsics=n_intr,
    )
