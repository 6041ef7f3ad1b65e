"""Integration calibration T_b_w: the rigid fit, with the seed's linear fit beside it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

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
    # the linear fit recomputed by numpy's least squares: the comparison reports its figures
    A = np.column_stack([P_w, np.ones(len(P_w))])
    X, *_ = np.linalg.lstsq(A, P_b, rcond=None)
    M = X[:3].T
    lin_rms = np.sqrt(np.mean(np.sum((A @ X - P_b) ** 2, axis=1)))
    rig_rms = np.sqrt(np.mean(res.rigid.residuals**2))
    assert c.rms_ratio == pytest.approx(lin_rms / rig_rms, rel=1e-9)
    assert c.orthogonality_error == pytest.approx(np.linalg.norm(M.T @ M - np.eye(3)), rel=1e-6)
    assert c.det == pytest.approx(np.linalg.det(M), rel=1e-9)
    # six more free parameters absorb sigma^2 chi2(6) of the rigid fit's sigma^2 chi2(3N - 6):
    # rms_ratio^2 = 1 - chi2(6) / (3N - 6), with chi2(6) in [0.68, 18.5] at 1 % two-sided
    n = 3 * len(P_w) - 6
    lo, hi = np.sqrt(1 - chi2.ppf([0.995, 0.005], 6) / n)
    assert lo < c.rms_ratio < hi, (lo, c.rms_ratio, hi)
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
