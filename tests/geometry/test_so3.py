"""SO(3) maps: one vector and batches through the same exp and log, against scipy."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calbench.geometry import so3


def test_so3_exp_and_log_agree_with_scipy_one_vector_and_batches() -> None:
    rng = np.random.default_rng(5)
    phi = rng.normal(size=(7, 3))
    phi[0] = 0.0
    phi[1] *= (np.pi - 1e-4) / np.linalg.norm(phi[1])  # the branch near pi
    phi[2] *= 1e-9 / np.linalg.norm(phi[2])
    R = Rotation.from_rotvec(phi).as_matrix()
    np.testing.assert_allclose(so3.exp(phi), R, atol=1e-15)
    np.testing.assert_allclose(so3.exp(phi[3]), R[3], atol=1e-15)
    np.testing.assert_allclose(so3.log(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(so3.log(R.reshape(7, 1, 3, 3)), so3.log(R)[:, None], atol=0)


def test_right_jacobian_and_its_inverse() -> None:
    phi = np.array([0.4, -0.7, 0.2])
    np.testing.assert_allclose(so3.jr(phi) @ so3.jr_inv(phi[None])[0], np.eye(3), atol=1e-12)
    # Exp(phi + d) ~ Exp(phi) Exp(Jr(phi) d) to first order
    d = 1e-6 * np.array([1.0, -2.0, 0.5])
    lhs = so3.exp(phi + d)
    rhs = so3.exp(phi) @ so3.exp(so3.jr(phi) @ d)
    np.testing.assert_allclose(lhs, rhs, atol=1e-11)
