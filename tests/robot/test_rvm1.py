"""The RV-M1 (seed 002): forward model, Jacobians against finite differences, the geometric
inverse kinematics of Eq. 4-10 and its joint-limit and reach failures."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.robot.model import KinematicArm, check_joint_limits
from calbench.robot.presets import rvm1_nominal
from calbench.robot.rvm1 import PARAMETER_NAMES, RVM1Arm


def test_straight_up_and_stretched_horizontally_reach_557_mm() -> None:
    arm = rvm1_nominal()
    np.testing.assert_allclose(arm.tool_points(np.zeros(5)), [[0, 0.557, 0]], atol=1e-15)
    stretched = np.array([0.0, np.pi / 2, 0.0, 0.0, 0.3])
    np.testing.assert_allclose(arm.tool_points(stretched), [[0, 0, 0.557]], atol=1e-15)
    turned = stretched + [np.pi / 2, 0, 0, 0, 0]
    np.testing.assert_allclose(arm.tool_points(turned), [[0.557, 0, 0]], atol=1e-15)
    assert isinstance(arm, KinematicArm)


@pytest.mark.parametrize("seed", [None, 1])
def test_jacobians_match_central_differences(seed: int | None, central_diff) -> None:
    arm = rvm1_nominal()
    if seed is not None:
        arm = arm.with_parameters(arm.parameters + np.random.default_rng(seed).normal(0, 0.01, 8))
    q = np.random.default_rng(2).uniform(arm.lower, arm.upper, size=(10, 5))
    numeric = central_diff(lambda p: arm.with_parameters(p).tool_points(q), arm.parameters, 1e-6)
    np.testing.assert_allclose(arm.tool_jacobian_parameters(q), numeric, atol=1e-9)
    numeric_q = np.stack([central_diff(arm.tool_points, row, 1e-6)[0] for row in q])
    np.testing.assert_allclose(arm.tool_jacobian_joints(q), numeric_q, atol=1e-9)


def test_geometric_inverse_kinematics_round_trip_with_a_horizontal_grip() -> None:
    arm = rvm1_nominal()
    rng = np.random.default_rng(3)
    radius, height, waist = (
        rng.uniform(0.42, 0.54, 30),
        rng.uniform(-0.1, 0.1, 30),
        rng.uniform(-2, 2, 30),
    )
    targets = np.c_[radius * np.sin(waist), height, radius * np.cos(waist)]
    q0 = np.zeros((30, 5))
    q0[:, 4] = 0.7
    result = arm.inverse_kinematics(targets, q0)
    assert result.success.all(), result.reasons
    np.testing.assert_allclose(arm.tool_points(result.q), targets, atol=1e-12)
    grip = arm.link_transforms(result.q)[:, :3, 2]
    np.testing.assert_allclose(grip[:, 1], 0.0, atol=1e-12)  # horizontal grip
    np.testing.assert_allclose(result.q[:, 4], 0.7)
    check_joint_limits(arm, result.q)


def test_inverse_kinematics_recovers_the_joints_of_any_grip_angle() -> None:
    arm = rvm1_nominal()
    arm = arm.with_parameters(arm.parameters + [0.002, -0.001, 0.003, 0.01, -0.02, 0.015, 0.01, 0])
    q = np.array([[0.4, 0.6, -0.9, 0.3, 0.2], [-1.2, 1.2, -0.4, -0.5, -1.0]])
    grip = arm.link_transforms(q)[:, :3, 2]
    for row, g in zip(q, grip, strict=True):
        result = arm.inverse_kinematics(arm.tool_points(row), row, grip_angle=np.arcsin(g[1]))
        np.testing.assert_allclose(result.q[0], row, atol=1e-10)


def test_limits_and_reach_are_named() -> None:
    arm = rvm1_nominal()
    result = arm.inverse_kinematics([[0.0, 0.0, 0.612], [0.0, 0.0, 0.30], [0.0, -0.35, 0.2]])
    assert result.reasons[0] == "point is 612 mm from the shoulder, beyond the 557 mm reach"
    assert result.reasons[1].startswith("elbow would need -1")
    assert result.reasons[1].endswith("outside [-110.0, 0.0] deg")
    assert result.reasons[2].startswith("shoulder would need")
    assert not result.success.any()
    near = arm.inverse_kinematics([[0.0, 0.02, 0.16]])
    assert "closer than the 90 mm the upper arm and forearm fold to" in near.reasons[0]


def test_bad_parameters_are_refused() -> None:
    arm = rvm1_nominal()
    with pytest.raises(InvalidInputError, match="positive lengths"):
        arm.with_parameters([0.25, -0.16, 0.147, 0, 0, 0, 0, 0])
    with pytest.raises(InvalidInputError, match="lacks parameters"):
        RVM1Arm.from_parameters("x", {"L1": 0.2}, arm.lower, arm.upper)
    assert arm.parameter_names == PARAMETER_NAMES
