"""Hand-eye noise model: the reported covariance of X and Z against the observed spread, in
both set-ups (AX = XB eye-in-hand, AX = ZB eye-to-hand), with the pose noise known."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.solve.handeye import calibrate_hand_eye

SR, ST = np.radians(0.5), 1e-3  # pose noise std of robot and camera: rad, m
X_TRUE = from_rotvec_t([0.3, -0.5, 1.2], [0.05, -0.03, 0.10])
Z_TRUE = from_rotvec_t([0.1, 0.2, -0.3], [0.6, 0.1, 0.2])


def _poses(n: int, rng: np.random.Generator, setup: str):
    """True hand poses (n, 4, 4) and target-in-camera poses consistent with X_TRUE, Z_TRUE."""
    H = from_rotvec_t(rng.normal(0, 0.6, (n, 3)), rng.uniform(-0.3, 0.3, (n, 3)) + [0.3, 0, 0.5])
    A = H if setup == "eye_in_hand" else invert(H)
    return H, invert(X_TRUE) @ invert(A) @ Z_TRUE


def _perturb(T: np.ndarray, sigma_rot: float, sigma_trans: float, rng: np.random.Generator):
    """Right-multiplied rotation noise (rad) and additive translation noise (m) on (N, 4, 4),
    the noise model the solver documents for both the robot and the camera poses."""
    out = T.copy()
    noise = Rotation.from_rotvec(rng.normal(0.0, sigma_rot, (len(T), 3))).as_matrix()
    out[:, :3, :3] = T[:, :3, :3] @ noise
    out[:, :3, 3] += rng.normal(0.0, sigma_trans, (len(T), 3))
    return out


def _body_error(T: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """(rotvec of R^T R_true, t_true - t) (6,): the body perturbation of HandEyeResult.cov."""
    rv = Rotation.from_matrix(T[:3, :3].T @ T_true[:3, :3]).as_rotvec()
    return np.concatenate([rv, T_true[:3, 3] - T[:3, 3]])


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_with_the_noise_given_the_reported_covariance_is_the_spread_in_both_setups(setup):
    """The noise Jacobians against the observed spread, not against hand_eye_floor (which uses
    the same Jacobians): with sigma given, the covariance is the model's alone (the estimate
    of sigma is tested in test_handeye.py)."""
    rng = np.random.default_rng(11)
    H, B = _poses(20, rng, setup)
    n = 100
    blocks = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12))  # rot X, t X, rot Z, t Z
    m2, err2, rep2 = [], [], []
    for _ in range(n):
        res = calibrate_hand_eye(_perturb(H, SR, ST, rng), _perturb(B, SR, ST, rng),
                                 setup=setup, sigma_rot=SR, sigma_trans=ST)
        e = np.concatenate([_body_error(res.X, X_TRUE), _body_error(res.Z, Z_TRUE)])
        m2.append([e[b] @ np.linalg.solve(res.cov[b, b], e[b]) for b in blocks])
        err2.append([e[:3] @ e[:3], e[3:6] @ e[3:6]])
        rep2.append(3 * np.square(res.std_X))
    # Each block's squared Mahalanobis norm is chi2(3) if the covariance is right (whatever its
    # shape), so over 100 draws their sum is chi2(300): at a family-wise 1 % over the 8 blocks
    # of the two setups (0.125 % each, two-sided) the RMS ratio lies in [0.87, 1.13]
    lo, hi = np.sqrt(chi2.ppf([0.01 / 16, 1 - 0.01 / 16], 3 * n) / (3 * n))
    ratio = np.sqrt(np.mean(m2, axis=0) / 3)
    assert np.all((ratio > lo) & (ratio < hi)), (lo, hi, ratio)
    # The figure a user reads, std_X: E|e|^2 = 3 std_X^2 exactly; with an anisotropic error the
    # sum has at least n degrees of freedom: chi2(100) at 0.25 % each gives [0.79, 1.22]
    lo, hi = np.sqrt(chi2.ppf([0.01 / 8, 1 - 0.01 / 8], n) / n)
    shown = np.sqrt(np.mean(err2, axis=0) / np.mean(rep2, axis=0))
    assert np.all((shown > lo) & (shown < hi)), (lo, hi, shown)
