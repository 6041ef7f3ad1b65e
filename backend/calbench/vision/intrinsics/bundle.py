"""Bundle adjustment of one camera over views of a planar target (step 2 of `vision.intrinsics`).

Levenberg-Marquardt on the reprojection residuals r = project(K, dist, T_c_w_j, X_i) - u_ij
over the state (fx, fy, cx, cy, the free distortion coefficients; rvec_j, tvec_j per view). The
Jacobian is block-sparse (each view's rows touch its own 6 pose columns and the shared
intrinsics), so each step solves the normal equations through the Schur complement on the
intrinsics, S = U - sum_j W_j V_j^-1 W_j^T (`vision._schur_lm`, re-exported here); derivatives
are `cv2.projectPoints`' analytic ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.vision._schur_lm import NormalEquations as NormalEquations
from calbench.vision._schur_lm import schur_complement as schur_complement
from calbench.vision._schur_lm import schur_levenberg_marquardt
from calbench.vision._schur_lm import total_cost as total_cost


@dataclass
class BundleState:
    """The refined state: K (3, 3) px, dist (5 or 8,) in OpenCV's order, and per view the
    rvec (3,) rad and tvec (3,) m of T_c_g."""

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


def levenberg_marquardt(objs, imgs, st: BundleState, free, max_iterations: int = 100):
    """Minimise the squared reprojection error over intrinsics and poses from st.

    Stops after a step that lowered the cost by less than 1e-10 of it, or when none lowers it.
    Returns (state, per-view residuals, NormalEquations at the state, iterations used).
    """
    return schur_levenberg_marquardt(
        lambda s: reprojection_residuals(objs, imgs, s, free),
        lambda s, da, db: _apply(s, free, da, db),
        st,
        lam0=1e-3,
        max_iterations=max_iterations,
        stop="relative",
        tol=1e-10,
    )
