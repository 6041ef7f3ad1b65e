"""Bundle adjustment of one camera over views of a planar target (step 2 of `vision.intrinsics`).

Levenberg-Marquardt on the reprojection residuals r = project(K, dist, T_c_w_j, X_i) - u_ij
over the state (fx, fy, cx, cy, the free distortion coefficients; rvec_j, tvec_j per view). The
Jacobian is block-sparse (each view's rows touch its own 6 pose columns and the shared
intrinsics), so each step solves the normal equations through the Schur complement on the
intrinsics, S = U - sum_j W_j V_j^-1 W_j^T; derivatives are `cv2.projectPoints`' analytic ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray


@dataclass
class BundleState:
    """The refined state: K (3, 3) px, dist (5 or 8,) in OpenCV's order, and per view the
    rvec (3,) rad and tvec (3,) m of T_c_w."""

    K: NDArray[np.float64]
    dist: NDArray[np.float64]
    rvecs: list[NDArray[np.float64]]
    tvecs: list[NDArray[np.float64]]

    def copy(self) -> BundleState:
        return BundleState(self.K.copy(), self.dist.copy(), [r.copy() for r in self.rvecs],
                           [t.copy() for t in self.tvecs])


def intrinsic_vector(st: BundleState, free: tuple[int, ...]) -> NDArray[np.float64]:
    """(fx, fy, cx, cy, the free distortion coefficients) of st: the intrinsic unknowns."""
    K = st.K
    return np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], st.dist[list(free)]])


@dataclass
class NormalEquations:
    """The normal equations J^T J, J^T r in Schur form, batched over the M views.

    U (m, m) and g_a (m,) on the intrinsics; V (M, 6, 6), W (M, m, 6) and g_b (M, 6) on the
    poses. Views with fewer points are zero-padded, which adds nothing to the sums.
    """

    U: NDArray[np.float64]
    g_a: NDArray[np.float64]
    V: NDArray[np.float64]
    W: NDArray[np.float64]
    g_b: NDArray[np.float64]


def reprojection_residuals(objs, imgs, st: BundleState, free: tuple[int, ...]):
    """Per-view residuals (2 N_j,) px at st and the NormalEquations there.

    objs: per view (N_j, 3) target points (m); imgs: per view (N_j, 2) observed pixels; free:
    indices of the free distortion coefficients.
    """
    cols = [6, 7, 8, 9] + [10 + i for i in free]
    rows = 2 * max(len(o) for o in objs)
    M = len(objs)
    Ja = np.zeros((M, rows, len(cols)))
    Jb = np.zeros((M, rows, 6))
    R = np.zeros((M, rows, 1))
    res = []
    for j, (o, u, rv, tv) in enumerate(zip(objs, imgs, st.rvecs, st.tvecs, strict=True)):
        uv, J = cv2.projectPoints(o, rv, tv, st.K, st.dist)
        r = (uv.reshape(-1, 2) - u).ravel()
        res.append(r)
        n = len(r)
        R[j, :n, 0] = r
        Ja[j, :n] = J[:, cols]
        Jb[j, :n] = J[:, :6]
    JaT, JbT = Ja.transpose(0, 2, 1), Jb.transpose(0, 2, 1)
    Ja_all = Ja.reshape(-1, len(cols))
    blocks = NormalEquations(
        U=Ja_all.T @ Ja_all,
        g_a=Ja_all.T @ R.ravel(),
        V=JbT @ Jb,
        W=JaT @ Jb,
        g_b=(JbT @ R)[:, :, 0],
    )
    return res, blocks


def _damped(A: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """A + lam diag(A) (Marquardt's scale-invariant damping), batched over leading axes."""
    idx = np.arange(A.shape[-1])
    out = A.copy()
    out[..., idx, idx] *= 1.0 + lam
    return out


def schur_complement(b: NormalEquations, lam: float):
    """S = U* - sum_j W_j V_j*^-1 W_j^T and the V_j*^-1, with damping lam."""
    Vinv = np.linalg.inv(_damped(b.V, lam))
    WV = b.W @ Vinv
    S = _damped(b.U, lam) - (WV @ b.W.transpose(0, 2, 1)).sum(axis=0)
    return S, Vinv, WV


def damped_step(b: NormalEquations, lam: float):
    """The damped Gauss-Newton step (d intrinsics (m,), d poses (M, 6)) for J d = -r."""
    S, Vinv, WV = schur_complement(b, lam)
    rhs = b.g_a - (WV @ b.g_b[:, :, None]).sum(axis=0)[:, 0]
    da = -np.linalg.solve(S, rhs)
    rhs_b = b.g_b + (b.W.transpose(0, 2, 1) @ da)
    db = -(Vinv @ rhs_b[:, :, None])[:, :, 0]
    return da, db


def _apply(st: BundleState, free, da, db) -> BundleState:
    new = st.copy()
    new.K[0, 0] += da[0]
    new.K[1, 1] += da[1]
    new.K[0, 2] += da[2]
    new.K[1, 2] += da[3]
    new.dist[list(free)] += da[4:]
    for j, d in enumerate(db):
        new.rvecs[j] = new.rvecs[j] + d[:3]
        new.tvecs[j] = new.tvecs[j] + d[3:]
    return new


def total_cost(res: Sequence[NDArray[np.float64]]) -> float:
    """Sum of squared residuals (px^2) over the views."""
    return sum(float(r @ r) for r in res)


def levenberg_marquardt(objs, imgs, st: BundleState, free, max_iterations: int = 100):
    """Minimise the squared reprojection error over intrinsics and poses from st.

    Returns (state, per-view residuals, NormalEquations at the state, iterations used).
    """
    res, blocks = reprojection_residuals(objs, imgs, st, free)
    cost = total_cost(res)
    lam = 1e-3
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        accepted = False
        while lam < 1e12:
            try:
                da, db = damped_step(blocks, lam)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            trial = _apply(st, free, da, db)
            res_t, blocks_t = reprojection_residuals(objs, imgs, trial, free)
            cost_t = total_cost(res_t)
            if np.isfinite(cost_t) and cost_t < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            break
        decrease = (cost - cost_t) / max(cost, 1e-300)
        st, res, blocks, cost = trial, res_t, blocks_t, cost_t
        lam = max(lam / 10.0, 1e-9)
        if decrease < 1e-10:
            break
    return st, res, blocks, iterations
