"""Integration calibration T_b_w: the rigid fit, with the seed's linear fit beside it."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.geometry.se3 import from_rotvec_t, rotation_angle, transform_points
from calbench.io.integration_format import integration_to_dict
from calbench.solve.integration import calibrate_integration, calibrate_integration_from_joints
from calbench.vision.targets import DotGrid

T_B_W = from_rotvec_t([0.05, -0.02, 1.4], [0.3, 0.2, -0.75])
SIGMA = 0.5e-3


def _dots(heights):
    P = DotGrid().object_points()
    return np.vstack([P + [0.0, 0.0, h] for h in heights])


def test_single_plate_height_uses_the_rigid_fit_and_records_why_not_the_linear():
    rng = np.random.default_rng(0)
    P_w = _dots((0.0,))
    P_b = transform_points(T_B_W, P_w) + rng.normal(0, SIGMA, P_w.shape)
    res = calibrate_integration(P_w, P_b)
    assert res.linear is None and res.comparison is None
    assert "rank-deficient (9 of 12)" in res.linear_reason
    angle = rotation_angle(res.T_b_w[:3, :3] @ T_B_W[:3, :3].T)
    assert angle < 4 * np.sqrt(3) * res.rigid.std_rotation
    assert np.linalg.norm(res.T_b_w[:3, 3] - T_B_W[:3, 3]) < 4 * np.sqrt(3) * (
        res.rigid.std_translation
    )
    assert res.rigid.residuals.shape == (len(P_w),)
    assert integration_to_dict(res)["linear"] is None


def test_three_plate_heights_compare_both_fits():
    rng = np.random.default_rng(1)
    P_w = _dots((0.0, 0.1, 0.2))
    P_b = transform_points(T_B_W, P_w) + rng.normal(0, SIGMA, P_w.shape)
    res = calibrate_integration(P_w, P_b)
    assert res.linear is not None and res.linear.rank == 12
    c = res.comparison
    # the linear fit is ~1.4x the floor (ANCHORS), so the difference of the two is about one
    # rigid std per axis: the single-plate bound holds for it too
    assert c.rotation_diff_rad < 4 * np.sqrt(3) * res.rigid.std_rotation
    assert c.rms_ratio <= 1.0  # six more free parameters fit the same data a little closer
    # |M^T M - I|_F of a noisy linear fit: expectation 8 sigma^2 tr((A^T A)^-1)[:3, :3]
    A = np.column_stack([P_w, np.ones(len(P_w))])
    predicted = np.sqrt(8 * SIGMA**2 * np.trace(np.linalg.inv(A.T @ A)[:3, :3]))
    assert 0.05 * predicted < c.orthogonality_error < 4 * predicted
    comparison = integration_to_dict(res)["comparison"]
    assert set(comparison) >= {"rotation_diff_rad", "translation_diff_m"}


class _Slider:
    name = "slider"
    joint_names = ("x", "y", "z")

    def tool_points(self, q):
        return transform_points(T_B_W, np.asarray(q))


def test_from_joints_maps_dots_through_the_arm_model():
    P_w = _dots((0.0,))
    res = calibrate_integration_from_joints(_Slider(), P_w, P_w)
    np.testing.assert_allclose(res.T_b_w, T_B_W, atol=1e-12)
    assert res.rigid.rms == pytest.approx(0.0, abs=1e-12)
