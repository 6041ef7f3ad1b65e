"""Hand-eye closed forms: every OpenCV AX = XB method and both AX = ZB methods (SHAH, LI), in
both set-ups, exact on noise-free pairs and refined to the same optimum as the default."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.solve.handeye import (
    HAND_EYE_METHODS,
    ROBOT_WORLD_METHODS,
    calibrate_hand_eye,
    calibrate_robot_world_hand_eye,
)

SR, ST = np.radians(0.5), 1e-3
X_TRUE = from_rotvec_t([0.3, -0.5, 1.2], [0.05, -0.03, 0.10])
Z_TRUE = from_rotvec_t([0.1, 0.2, -0.3], [0.6, 0.1, 0.2])
SETUPS = ("eye_in_hand", "eye_to_hand")


def _poses(n: int, rng: np.random.Generator, setup: str):
    """True hand poses (n, 4, 4) and target-in-camera poses consistent with X_TRUE, Z_TRUE."""
    H = from_rotvec_t(rng.normal(0, 0.6, (n, 3)), rng.uniform(-0.3, 0.3, (n, 3)) + [0.3, 0, 0.5])
    A = H if setup == "eye_in_hand" else invert(H)
    return H, invert(X_TRUE) @ invert(A) @ Z_TRUE


def _perturb(T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    out = T.copy()
    out[:, :3, :3] = T[:, :3, :3] @ Rotation.from_rotvec(rng.normal(0, SR, (len(T), 3))).as_matrix()
    out[:, :3, 3] += rng.normal(0.0, ST, (len(T), 3))
    return out


def _gap(T1: np.ndarray, T2: np.ndarray) -> tuple[float, float]:
    return rotation_angle(T1[:3, :3] @ T2[:3, :3].T), float(np.linalg.norm(T1[:3, 3] - T2[:3, 3]))


def _assert_same_optimum(res, ref) -> None:
    """Different starts, the whitening linearised at the first solution of each: equal to a
    tenth of the std (ANDREFF's start, the farthest, ends 0.07 std away eye-to-hand)."""
    s_rot, s_t = ref.std_X
    d_rot, d_t = _gap(res.X, ref.X)
    assert d_rot < 0.1 * s_rot and d_t < 0.1 * s_t, (d_rot / s_rot, d_t / s_t)


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("method", sorted(HAND_EYE_METHODS))
def test_every_opencv_axxb_method_is_exact_without_noise_and_refines_to_the_optimum(
    method: str, setup: str
) -> None:
    rng = np.random.default_rng(21)
    H, B = _poses(15, rng, setup)
    exact = calibrate_hand_eye(H, B, setup=setup, method=method, refine=False)
    assert exact.method == method and not exact.refined
    for T, T_true in ((exact.X_closed_form, X_TRUE), (exact.Z_closed_form, Z_TRUE)):
        d_rot, d_t = _gap(T, T_true)
        assert d_rot < 1e-6 and d_t < 1e-6, (d_rot, d_t)
    Hn, Bn = _perturb(H, rng), _perturb(B, rng)
    res = calibrate_hand_eye(Hn, Bn, setup=setup, method=method, sigma_rot=SR, sigma_trans=ST)
    _assert_same_optimum(res, calibrate_hand_eye(Hn, Bn, setup=setup, sigma_rot=SR,
                                                 sigma_trans=ST))


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("method", sorted(ROBOT_WORLD_METHODS))
def test_both_axzb_methods_are_exact_without_noise_and_refine_to_the_optimum(
    method: str, setup: str
) -> None:
    rng = np.random.default_rng(22)
    H, B = _poses(15, rng, setup)
    exact = calibrate_robot_world_hand_eye(H, B, setup=setup, method=method, refine=False)
    assert exact.method == method
    for T, T_true in ((exact.X_closed_form, X_TRUE), (exact.Z_closed_form, Z_TRUE)):
        d_rot, d_t = _gap(T, T_true)
        assert d_rot < 1e-6 and d_t < 1e-6, (d_rot, d_t)
    Hn, Bn = _perturb(H, rng), _perturb(B, rng)
    res = calibrate_robot_world_hand_eye(Hn, Bn, setup=setup, method=method, sigma_rot=SR,
                                         sigma_trans=ST)
    _assert_same_optimum(res, calibrate_hand_eye(Hn, Bn, setup=setup, sigma_rot=SR,
                                                 sigma_trans=ST))
