"""The pose noise of hand-eye pairs, estimated from the residuals of a fit (`solve.handeye`).

When the noise std of the robot and camera poses are not given, the whitening of the hand-eye
refinement (and so the reported covariance) needs them from the data: three variances (robot
rotation, camera rotation, and translation shared by both) by restricted maximum likelihood,
started from a moment fit. Only their ratio matters for X and Z; their size sets the std.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize, nnls


def _moment_variances(rr, rt, c_ar, c_t) -> NDArray[np.float64]:
    """Starting variances (robot rot, camera rot, translation) by moments: the expected squared
    norms, rotation 3 (s_ra^2 + s_rb^2) and translation s_ra^2 c_ar + s_t^2 c_t, fitted by
    non-negative least squares (camera rotation does not move the target origin)."""
    n, mr, mt = len(rr), np.median(rr), np.median(rt)
    M = np.zeros((2 * n, 3))
    M[:n, :2] = 3.0 / mr
    M[n:, 0] = c_ar / mt
    M[n:, 2] = c_t / mt
    var, _ = nnls(M, np.concatenate([rr / mr, rt / mt]))
    return var


def estimate_pose_noise(
    r: NDArray[np.float64],
    Ka: NDArray[np.float64],
    Kb: NDArray[np.float64],
    J: NDArray[np.float64],
    w: NDArray[np.float64],
) -> tuple[float, float, float, float]:
    """Pose noise std (robot rot rad, trans m, camera rot rad, trans m) from the residuals
    r (N, 6) (log R_E, t_E) at the fit; Ka, Kb (N, 6, 6): d r_i / d (hand, camera pose noise);
    J (N, 6, 12): d r_i / d (X, Z) perturbations, unwhitened; w (N,): pair weights (0 drops).

    Restricted maximum likelihood (REML) of the three variances (robot rotation, camera
    rotation, translation shared by robot and camera) over the pairs within 5x the median
    residual: the Gaussian likelihood of the r_i under the first-order covariances
    Sigma_i = s_ra^2 Ka Ka^T + ... (with their rotation-translation cross terms, which split the
    rotation noise between robot and camera), plus log det(J^T Sigma^-1 J) for the 12
    parameters the fit took from the residuals: the degrees-of-freedom correction (6N - 12)
    that plain moments or ML lack, without which the noise and the reported std come out low.
    Started from the moment fit; the translation variance kept >= 1e-3 of what explains the
    translation residuals alone (at zero a pair's covariance is of rank 2).
    """
    rr = np.sum(r[:, :3] ** 2, axis=1)
    rt = np.sum(r[:, 3:] ** 2, axis=1)
    keep = (w > 0) & (rr <= 5 * np.median(rr[w > 0])) & (rt <= 5 * np.median(rt[w > 0]))
    r, Ka, Kb, J = r[keep], Ka[keep], Kb[keep], J[keep]
    c_ar = np.sum(Ka[:, 3:, :3] ** 2, axis=(1, 2))
    c_t = np.sum(Ka[:, 3:, 3:] ** 2, axis=(1, 2)) + np.sum(Kb[:, 3:, 3:] ** 2, axis=(1, 2))
    scale = np.array([np.median(rr[keep]) / 3, np.median(rr[keep]) / 3,
                      np.median(rt[keep]) / np.median(c_t)])
    start = np.maximum(_moment_variances(rr[keep], rt[keep], c_ar, c_t), 1e-3 * scale)
    # covariance of r_i per unit variance: robot rotation, camera rotation, translation
    basis = np.stack([
        Ka[:, :, :3] @ np.swapaxes(Ka[:, :, :3], -1, -2),
        Kb[:, :, :3] @ np.swapaxes(Kb[:, :, :3], -1, -2),
        Ka[:, :, 3:] @ np.swapaxes(Ka[:, :, 3:], -1, -2)
        + Kb[:, :, 3:] @ np.swapaxes(Kb[:, :, 3:], -1, -2),
    ])

    def neg_log_restricted_likelihood(log_v):
        cov = np.einsum("k,knij->nij", scale * np.exp(log_v), basis)
        L = np.linalg.cholesky(cov)
        Linv = np.linalg.inv(L)
        wr = np.einsum("nij,nj->ni", Linv, r)
        wJ = (Linv @ J).reshape(-1, 12)
        logdet_info = np.linalg.slogdet(wJ.T @ wJ)[1]
        return 2 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2))) + np.sum(wr**2) + logdet_info

    lo = np.log([1e-8, 1e-8, 1e-3])
    x0 = np.clip(np.log(start / scale), lo + 1e-9, None)
    sol = minimize(neg_log_restricted_likelihood, x0, method="L-BFGS-B",
                   bounds=[(a, np.log(1e3)) for a in lo])
    s_ra, s_rb, s_t = np.sqrt(scale * np.exp(sol.x))
    return float(s_ra), float(s_t), float(s_rb), float(s_t)
