"""Hand-eye calibration from poses: AX = XB and AX = ZB, refined to the Cramer-Rao floor.

Data: N pairs of the hand (tool t) pose in the robot base, T_b_t_i (robot readings), and the
target pose in the camera, T_c_g_i (a detector). Both setups reduce to one equation per pair,
A_i X B_i = Z with B_i = T_c_g_i:

- eye-in-hand (camera on the hand, target fixed): A_i = T_b_t_i, X = T_t_c, Z = T_b_g;
- eye-to-hand (camera fixed, target on the hand): A_i = inv(T_b_t_i), X = T_b_c, Z = T_t_g.

The result documents name X and Z in words ("T_hand_cam", "T_base_target", "T_base_cam",
"T_hand_target", `HandEyeResult.frames`) for their readers.

A closed form seeds the solve (`solve.handeye_closed_form`): Park & Martin's AX = XB on relative
motions in numpy (default PARK_NUMPY) or OpenCV's (`cv2.calibrateHandEye`: TSAI, PARK, HORAUD,
ANDREFF, DANIILIDIS), followed by the mean of A_i X B_i for Z; or OpenCV's AX = ZB solvers
(`cv2.calibrateRobotWorldHandEye`: SHAH, LI). The refinement is a maximum-likelihood solve on
the absolute pairs: the state is a body perturbation (rotation vector, translation) of X and of
Z, 12 parameters; the residual of pair i is r_i = (log R_E, t_E) of E_i = Z^-1 A_i X B_i; each
r_i is whitened by the covariance its pose noise induces to first order (rotation noise
right-multiplied, translation noise additive, std sigma_rot rad and sigma_trans m for robot and
camera), so that sum |L_i^-1 r_i|^2 is the negative log-likelihood and sigma^2 (J^T J)^-1 at the
truth is the floor. Solved by MINPACK's Levenberg-Marquardt (`scipy.optimize.leastsq`) with the
analytic Jacobian; the whitening is recomputed once at the first solution. Robust mode
down-weights pairs by their Mahalanobis distance (Huber), then drops and lists those beyond the
chi-square(6) quantile that an inlier pair exceeds with probability 0.1 % / N (a family-wise 0.1
% false alarm rate). When the pose noise is not given it is estimated from the residuals
(`solve.handeye_noise`); the summary document is `io.handeye_format`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import leastsq
from scipy.stats import chi2

from calbench.errors import DegenerateDataError, InvalidInputError, SolverError
from calbench.geometry import so3
from calbench.geometry.se3 import check_transform, from_R_t, invert, nearest_rotation
from calbench.solve.handeye_closed_form import (
    HAND_EYE_METHODS,
    PARK_NUMPY,
    ROBOT_WORLD_METHODS,
    closed_form_axxb,
    closed_form_axzb,
)
from calbench.solve.handeye_noise import estimate_pose_noise

__all__ = [
    "HAND_EYE_METHODS",
    "PARK_NUMPY",
    "ROBOT_WORLD_METHODS",
    "HandEyeResult",
    "Setup",
    "calibrate_hand_eye",
    "calibrate_robot_world_hand_eye",
    "hand_eye_floor",
    "pose_scatter",
]

Setup = Literal["eye_in_hand", "eye_to_hand"]
_FRAMES = {"eye_in_hand": ("T_hand_cam", "T_base_target"),
           "eye_to_hand": ("T_base_cam", "T_hand_target")}
_HUBER_D = float(np.sqrt(chi2.ppf(0.95, 6)))


@dataclass(frozen=True, eq=False)
class HandEyeResult:
    """A hand-eye solution with its evidence.

    X, Z: (4, 4), named by `frames` (eye-in-hand: X = T_t_c "T_hand_cam", Z = T_b_g
    "T_base_target"; eye-to-hand: X = T_b_c "T_base_cam", Z = T_t_g "T_hand_target");
    X_closed_form, Z_closed_form: the seed of the refinement; method: the closed form used;
    cov: (12, 12) covariance of the body perturbations (rotvec X rad, t X m, rotvec Z, t Z)
    (zeros when not refined); residual_rot (N,) rad and
    residual_trans (N,) m of E_i = Z^-1 A_i X B_i; mahalanobis: (N,) whitened residual norms
    (about sqrt(6) for an inlier); weights: (N,) final pair weights; outliers: indices of the
    dropped pairs; sigma: (robot rot rad, robot trans m, camera rot rad, camera trans m) used,
    estimated from the residuals when not given.
    """

    setup: str
    X: NDArray[np.float64]
    Z: NDArray[np.float64]
    X_closed_form: NDArray[np.float64]
    Z_closed_form: NDArray[np.float64]
    method: str
    refined: bool
    cov: NDArray[np.float64]
    residual_rot: NDArray[np.float64]
    residual_trans: NDArray[np.float64]
    mahalanobis: NDArray[np.float64]
    weights: NDArray[np.float64]
    outliers: tuple[int, ...]
    sigma: tuple[float, float, float, float]

    @property
    def frames(self) -> tuple[str, str]:
        """The document names of (X, Z) for this setup."""
        return _FRAMES[self.setup]

    @property
    def std_X(self) -> tuple[float, float]:
        """(rotation, translation) std of X: RMS over axes, rad and metres."""
        d = np.diag(self.cov)
        return float(np.sqrt(d[:3].mean())), float(np.sqrt(d[3:6].mean()))


def _check_pairs(T_b_t: ArrayLike, T_c_g: ArrayLike, setup: str):
    """(A, B, G) of the pairs: A (N, 4, 4) per `setup` (module docstring), B = T_c_g, and G
    (N, 6, 6) mapping the hand's pose noise to A's (None eye-in-hand, where A is the pose)."""
    if setup not in _FRAMES:
        raise InvalidInputError(f"setup must be 'eye_in_hand' or 'eye_to_hand', got {setup!r}")
    H = check_transform(T_b_t, "T_b_t")
    B = check_transform(T_c_g, "T_c_g")
    if H.ndim != 3 or H.shape != B.shape:
        raise InvalidInputError(
            f"T_b_t and T_c_g must be (N, 4, 4) of the same N, got {H.shape} "
            f"and {B.shape}"
        )
    if len(H) < 3:
        raise DegenerateDataError(f"hand-eye calibration needs at least 3 pose pairs, got {len(H)}")
    if setup == "eye_in_hand":
        return H, B, None
    # A = inv(H): hand noise (right rotation dtheta, additive dt) maps to A's noise through G
    Rh_t = np.swapaxes(H[:, :3, :3], -1, -2)
    G = np.zeros((len(H), 6, 6))
    G[:, :3, :3] = -H[:, :3, :3]
    G[:, 3:, :3] = -so3.skew(np.einsum("nij,nj->ni", Rh_t, H[:, :3, 3]))
    G[:, 3:, 3:] = -Rh_t
    return invert(H), B, G


def _check_rotations(A: NDArray[np.float64]) -> None:
    """Refuse hand motions that cannot determine X: too little rotation, or one axis only."""
    rel = np.swapaxes(A[0, :3, :3], -1, -2) @ A[1:, :3, :3]
    rv = so3.log(rel)
    angles = np.linalg.norm(rv, axis=1)
    moving = rv[angles > np.radians(1.0)]
    if len(moving) < 2:
        raise DegenerateDataError(
            "the hand poses rotate by less than 1 deg from the first pose: AX = XB needs "
            "rotations about at least two different axes"
        )
    axes = moving / np.linalg.norm(moving, axis=1, keepdims=True)
    if np.linalg.svd(axes, compute_uv=False)[1] < 0.05 * np.sqrt(len(axes)):
        raise DegenerateDataError(
            "all hand rotations are about one axis: the translation of X along it is "
            "undetermined; add poses rotating about a second axis"
        )


def _mean_pose(T: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weighted chordal mean of poses (N, 4, 4): projected mean rotation, mean translation."""
    R = nearest_rotation(np.einsum("n,nij->ij", w, T[:, :3, :3]))
    return from_R_t(R, (w @ T[:, :3, 3]) / w.sum())


def pose_scatter(T: ArrayLike) -> tuple[float, float]:
    """RMS scatter of poses (N, 4, 4) about their mean: (position m, rotation rad).

    The quality measure of a hand-eye solution when applied to A_i X B_i (should be constant).
    """
    T = check_transform(T, "T")
    M = _mean_pose(T, np.ones(len(T)))
    rv = so3.log(M[:3, :3].T @ T[:, :3, :3])
    pos = np.sqrt(np.mean(np.sum((T[:, :3, 3] - M[:3, 3]) ** 2, axis=1)))
    return float(pos), float(np.sqrt(np.mean(np.sum(rv**2, axis=1))))


def _apply(T0: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
    """T0 perturbed by p = (rotvec, dt): R0 Exp(rotvec), t0 + dt."""
    return from_R_t(T0[:3, :3] @ so3.exp(p[:3]), T0[:3, 3] + p[3:])


def _residuals(A, B, X, Z):
    """Per-pair residuals (N, 6) (log R_E, t_E) of E_i = Z^-1 A_i X B_i, and E (N, 4, 4)."""
    E = invert(Z) @ A @ X @ B
    return np.concatenate([so3.log(E[:, :3, :3]), E[:, :3, 3]], axis=1), E


def _noise_jacobians(A, B, X, Z, G):
    """d r_i / d (hand noise), d r_i / d (camera noise): (N, 6, 6) each, noise (dtheta, dt)."""
    Rz_t_Ra = Z[:3, :3].T @ A[:, :3, :3]
    v = B[:, :3, 3] @ X[:3, :3].T + X[:3, 3]
    Ka = np.zeros((len(A), 6, 6))
    Ka[:, :3, :3] = np.swapaxes(B[:, :3, :3], -1, -2) @ X[:3, :3].T
    Ka[:, 3:, :3] = -Rz_t_Ra @ so3.skew(v)
    Ka[:, 3:, 3:] = Z[:3, :3].T
    if G is not None:
        Ka = Ka @ G
    Kb = np.zeros((len(A), 6, 6))
    Kb[:, :3, :3] = np.eye(3)
    Kb[:, 3:, 3:] = Rz_t_Ra @ X[:3, :3]
    return Ka, Kb


def _pair_whitening(Ka, Kb, sigma) -> NDArray[np.float64]:
    """L_i^-1 (N, 6, 6) with L_i L_i^T the first-order covariance of r_i from the pose noise."""
    sra, sta, srb, stb = sigma
    da = np.array([sra, sra, sra, sta, sta, sta]) ** 2
    db = np.array([srb, srb, srb, stb, stb, stb]) ** 2
    cov = (Ka * da) @ np.swapaxes(Ka, -1, -2) + (Kb * db) @ np.swapaxes(Kb, -1, -2)
    return np.linalg.inv(np.linalg.cholesky(cov))


def _jacobian(Rb_t, skew_tb, Rx, Rz, Rz_t_Ra, R_E, t_E, phi, p, out):
    """d r_i / d p, (N, 6, 12) written into out, for the perturbation parameters p of X and Z.

    From the pairs' blocks (Rb_t = R_B^T, skew_tb = skew(t_B)) and those of the perturbed state
    (Rx, Rz: rotations of X and Z; Rz_t_Ra = Rz^T R_A; R_E, t_E: E_i; phi = log R_E).
    """
    Jx, Jz = so3.jr(p[:3]), so3.jr(p[6:9])
    Jinv = so3.jr_inv(phi)
    out[:, :3, 0:3] = Jinv @ (Rb_t @ Jx)
    out[:, :3, 6:9] = -Jinv @ (np.swapaxes(R_E, -1, -2) @ Jz)
    out[:, 3:, 0:3] = -Rz_t_Ra @ (Rx @ skew_tb @ Jx)
    out[:, 3:, 3:6] = Rz_t_Ra
    out[:, 3:, 6:9] = so3.skew(t_E) @ Jz
    out[:, 3:, 9:12] = -Rz.T
    return out


def _jacobian_at(A, B, X, Z, E, phi):
    """d r_i / d p, (N, 6, 12), at p = 0: at X and Z themselves, E_i and phi = log R_E given."""
    Rz_t_Ra = Z[:3, :3].T @ A[:, :3, :3]
    return _jacobian(
        np.swapaxes(B[:, :3, :3], -1, -2), so3.skew(B[:, :3, 3]), X[:3, :3], Z[:3, :3],
        Rz_t_Ra, E[:, :3, :3], E[:, :3, 3], phi, np.zeros(12), np.zeros((len(A), 6, 12)),
    )


def _solve(A, B, X0, Z0, W, w):
    """Whitened, weighted least squares over (X, Z) from (X0, Z0); returns X, Z, J (whitened).

    The residual and its Jacobian are built from 3x3 blocks of the pairs (rotation, translation)
    held once, so that one evaluation costs a few dozen small array operations.
    """
    Ra, ta, tb = A[:, :3, :3], A[:, :3, 3], B[:, :3, 3]
    Rb, Rb_t = B[:, :3, :3], np.swapaxes(B[:, :3, :3], -1, -2)
    Ws = W * np.sqrt(w)[:, None, None]
    skew_tb = so3.skew(tb)
    J = np.zeros((len(A), 6, 12))
    state: dict = {}

    def evaluate(p):
        if state.get("p") is None or not np.array_equal(state["p"], p):
            Rx, Rz = X0[:3, :3] @ so3.exp(p[:3]), Z0[:3, :3] @ so3.exp(p[6:9])
            Rz_t_Ra = Rz.T @ Ra
            R_E = Rz_t_Ra @ (Rx @ Rb)
            t_E = Rz_t_Ra @ (tb @ Rx.T + X0[:3, 3] + p[3:6])[:, :, None]
            t_E = t_E[:, :, 0] + (ta - Z0[:3, 3] - p[9:12]) @ Rz
            r = np.concatenate([so3.log(R_E), t_E], axis=1)
            state.clear()
            state.update(p=p.copy(), Rx=Rx, Rz=Rz, Rz_t_Ra=Rz_t_Ra, R_E=R_E, t_E=t_E, r=r)
        return state

    def fun(p):
        return (Ws @ evaluate(p)["r"][:, :, None]).ravel()

    def jac(p):
        e = evaluate(p)
        if "J" in e:
            return e["J"]
        _jacobian(
            Rb_t, skew_tb, e["Rx"], e["Rz"], e["Rz_t_Ra"], e["R_E"], e["t_E"], e["r"][:, :3], p, J
        )
        e["J"] = (Ws @ J).reshape(-1, 12)
        return e["J"]

    # MINPACK's LM as least_squares(method="lm") runs it, without that wrapper's per-call
    # checks (about a third of a 20-pair solve)
    p, _, _, message, status = leastsq(
        fun, np.zeros(12), Dfun=jac, full_output=True, xtol=1e-8, ftol=1e-8
    )
    if status not in (1, 2, 3, 4):
        raise SolverError(f"hand-eye refinement did not converge: {message}")
    return _apply(X0, p[:6]), _apply(Z0, p[6:]), jac(p)


def _sigma_tuple(sigma_rot, sigma_trans):
    if sigma_rot is None or sigma_trans is None:
        return None
    sr = np.broadcast_to(np.asarray(sigma_rot, dtype=float), (2,))
    st = np.broadcast_to(np.asarray(sigma_trans, dtype=float), (2,))
    if np.any(np.concatenate([sr, st]) <= 0):
        raise InvalidInputError("sigma_rot and sigma_trans must be positive")
    return float(sr[0]), float(st[0]), float(sr[1]), float(st[1])


def _whitened_norms(A, B, X, Z, G, sigma, w):
    """(sigma used, whitening (N, 6, 6), Mahalanobis norms (N,)) at X, Z."""
    r, E = _residuals(A, B, X, Z)
    Ka, Kb = _noise_jacobians(A, B, X, Z, G)
    if sigma is None:
        J = _jacobian_at(A, B, X, Z, E, r[:, :3])
        sigma = estimate_pose_noise(r, Ka, Kb, J, w)
    W = _pair_whitening(Ka, Kb, sigma)
    return sigma, W, np.linalg.norm(np.einsum("nij,nj->ni", W, r), axis=1)


def _outlier_threshold(n: int) -> float:
    """Mahalanobis distance an inlier pair exceeds with probability 0.1 % / n (chi-square 6)."""
    return float(np.sqrt(chi2.isf(1e-3 / n, 6)))


def _refine(A, B, G, X0, Z0, sigma_given, robust: bool):
    w = np.ones(len(A))
    X, Z = X0, Z0
    passes = 6 if robust else (1 if sigma_given is not None else 2)
    sigma = sigma_given
    for k in range(passes):
        sigma, W, d = _whitened_norms(A, B, X, Z, G, sigma if robust else sigma_given, w)
        if robust:
            w = np.minimum(1.0, _HUBER_D / np.maximum(d, 1e-12))
            if k >= passes - 2:
                w = np.where(d > _outlier_threshold(len(A)), 0.0, 1.0)
        if np.count_nonzero(w) < 3:
            raise DegenerateDataError("fewer than 3 hand-eye pairs left after outlier rejection")
        X, Z, J = _solve(A, B, X, Z, W, w)
    sigma, _, d = _whitened_norms(A, B, X, Z, G, sigma, w)
    return X, Z, np.linalg.inv(J.T @ J), w, d, sigma


def _result(setup, pairs, X0, Z0, method, refine, robust, sigma_rot, sigma_trans):
    A, B, G = pairs
    sigma_given = _sigma_tuple(sigma_rot, sigma_trans)
    if refine:
        X, Z, cov, w, d, sigma = _refine(A, B, G, X0, Z0, sigma_given, robust)
    else:
        X, Z, w, cov = X0, Z0, np.ones(len(A)), np.zeros((12, 12))
        sigma, _, d = _whitened_norms(A, B, X, Z, G, sigma_given, w)
    r, _ = _residuals(A, B, X, Z)
    return HandEyeResult(
        setup=setup, X=X, Z=Z, X_closed_form=X0, Z_closed_form=Z0, method=method,
        refined=refine, cov=cov, residual_rot=np.linalg.norm(r[:, :3], axis=1),
        residual_trans=np.linalg.norm(r[:, 3:], axis=1), mahalanobis=d, weights=w,
        outliers=tuple(int(i) for i in np.flatnonzero(w == 0)), sigma=sigma,
    )


def calibrate_hand_eye(
    T_b_t: ArrayLike,
    T_c_g: ArrayLike,
    *,
    setup: Setup = "eye_in_hand",
    method: str = PARK_NUMPY,
    refine: bool = True,
    robust: bool = False,
    sigma_rot: float | Sequence[float] | None = None,
    sigma_trans: float | Sequence[float] | None = None,
) -> HandEyeResult:
    """AX = XB hand-eye calibration (a closed form) plus the whitened refinement.

    T_b_t: (N, 4, 4) hand (tool) poses in the base (metres); T_c_g: (N, 4, 4) target poses in
    the camera; setup: 'eye_in_hand' (X = T_t_c, Z = T_b_g) or 'eye_to_hand' (X = T_b_c,
    Z = T_t_g); method: the closed form, PARK_NUMPY or an OpenCV one
    (HAND_EYE_METHODS); sigma_rot (rad) / sigma_trans (m): pose noise std, one value or (robot,
    camera); estimated from the residuals when None (restricted maximum likelihood; only their
    ratio matters for X and Z).
    Raises DegenerateDataError for fewer than 3 pairs or rotations about one axis.
    """
    pairs = _check_pairs(T_b_t, T_c_g, setup)
    A, B, _ = pairs
    _check_rotations(A)
    X0 = closed_form_axxb(A, B, method)
    Z0 = _mean_pose(A @ X0 @ B, np.ones(len(A)))
    return _result(setup, pairs, X0, Z0, method, refine, robust, sigma_rot, sigma_trans)


def calibrate_robot_world_hand_eye(
    T_b_t: ArrayLike,
    T_c_g: ArrayLike,
    *,
    setup: Setup = "eye_in_hand",
    method: str = "SHAH",
    refine: bool = True,
    robust: bool = False,
    sigma_rot: float | Sequence[float] | None = None,
    sigma_trans: float | Sequence[float] | None = None,
) -> HandEyeResult:
    """AX = ZB hand-eye and robot-world calibration (cv2.calibrateRobotWorldHandEye, SHAH or
    LI) plus the same whitened refinement; arguments and frames as `calibrate_hand_eye`."""
    pairs = _check_pairs(T_b_t, T_c_g, setup)
    _check_rotations(pairs[0])
    X0, Z0 = closed_form_axzb(pairs[0], pairs[1], method)
    return _result(setup, pairs, X0, Z0, method, refine, robust, sigma_rot, sigma_trans)


def hand_eye_floor(
    T_b_t: ArrayLike,
    T_c_g: ArrayLike,
    X: ArrayLike,
    Z: ArrayLike,
    sigma: tuple[float, float, float, float],
    *,
    setup: Setup = "eye_in_hand",
) -> NDArray[np.float64]:
    """Cramer-Rao floor (12, 12) of (rotvec X, t X, rotvec Z, t Z) for noise-free poses.

    T_b_t, T_c_g: (N, 4, 4) true poses; X, Z: (4, 4) true solution; sigma:
    (robot rot rad, robot trans m, camera rot rad, camera trans m). (J^T J)^-1 of the whitened
    residuals of the refinement at the truth: no unbiased estimator does better.
    """
    A, B, G = _check_pairs(T_b_t, T_c_g, setup)
    X, Z = check_transform(X, "X"), check_transform(Z, "Z")
    r, E = _residuals(A, B, X, Z)
    Ka, Kb = _noise_jacobians(A, B, X, Z, G)
    W = _pair_whitening(Ka, Kb, sigma)
    J = W @ _jacobian_at(A, B, X, Z, E, r[:, :3])
    J = J.reshape(-1, 12)
    return np.linalg.inv(J.T @ J)
