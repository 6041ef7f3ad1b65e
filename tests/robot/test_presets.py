"""The preset arm models reproduce the seed papers' tables (converted to m and rad)."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.robot.presets import (
    kiwifruit_arm_nominal,
    robonaut_arm_nominal,
    robonaut_arm_truth,
    robonaut_daily,
    robonaut_neck_nominal,
    robonaut_neck_truth,
    rvm1_nominal,
)
from dh_reference import slow_tool_points


def test_robonaut_arm_nominal_is_table_1_in_si_units() -> None:
    arm = robonaut_arm_nominal()
    assert arm.convention == "modified" and arm.n_joints == 7
    assert arm.joint_names[0] == "shoulder_roll" and arm.joint_names[-1] == "wrist_yaw"
    np.testing.assert_allclose(
        [j.d for j in arm.joints], [0.3048, 0, 0.3683, 0, 0.3683, 0, -0.0127]
    )
    np.testing.assert_allclose(
        [j.a for j in arm.joints], [-0.0635, 0.0635, -0.0508, 0.0508, 0, 0, 0.0381]
    )
    np.testing.assert_allclose(
        np.degrees([j.alpha for j in arm.joints]), [-90, 90, -90, 90, -90, 90, 0]
    )
    assert np.degrees(arm.joints[5].theta_offset) == pytest.approx(-90.0)
    assert np.all(arm.lower < 0) and np.all(arm.upper > 0)


def test_robonaut_truth_is_table_2_and_daily_tables_change_offsets_only() -> None:
    truth = robonaut_arm_truth()
    assert truth.joints[0].d == pytest.approx(0.31856)
    assert truth.joints[6].a == pytest.approx(0.11358)
    assert np.degrees(truth.joints[0].theta_offset) == pytest.approx(-8.444)
    for table, first in [(3, -1.70), (4, 0.186)]:
        arm, neck = robonaut_daily(table)
        changed = np.flatnonzero(arm.parameters != truth.parameters)
        assert set(changed) <= set(arm.offset_parameter_indices)
        assert np.degrees(arm.joints[0].theta_offset) == pytest.approx(first)
        assert neck.n_joints == 3
    with pytest.raises(InvalidInputError, match="Tables 3 and 4"):
        robonaut_daily(2)


def test_robonaut_nominal_and_truth_differ_by_centimetres_as_in_the_paper() -> None:
    # The paper's mean error before calibration is 13.75 cm (arm and neck together).
    nominal, truth = robonaut_arm_nominal(), robonaut_arm_truth()
    q = np.random.default_rng(0).uniform(nominal.lower, nominal.upper, size=(500, 7))
    gaps = np.linalg.norm(nominal.tool_points(q) - truth.tool_points(q), axis=1)
    # its expectation over the joint ranges, from 2000 other configurations through the plain
    # 4x4 chain: the arm's share of the paper's 13.75 cm, below it and more than half of it
    q = np.random.default_rng(1).uniform(nominal.lower, nominal.upper, size=(2000, 7))
    slow = np.linalg.norm(slow_tool_points(nominal, q, np.eye(4))
                          - slow_tool_points(truth, q, np.eye(4)), axis=1)
    assert 0.5 * 0.1375 < slow.mean() < 0.1375
    # the two means agree within 4 standard errors of their difference (about 2 mm)
    se = np.sqrt(gaps.var(ddof=1) / len(gaps) + slow.var(ddof=1) / len(slow))
    assert abs(gaps.mean() - slow.mean()) < 4 * se


def test_robonaut_neck_ends_in_a_fixed_eye_row() -> None:
    for neck in (robonaut_neck_nominal(), robonaut_neck_truth()):
        assert neck.joint_names == ("neck_yaw", "neck_pitch", "neck_roll")
        assert neck.lower[2] == neck.upper[2] == 0.0
        eye = neck.link_transforms(np.zeros(3))
        assert eye.shape == (1, 4, 4)
    assert robonaut_neck_nominal().joints[0].d == pytest.approx(0.28575)
    assert np.degrees(robonaut_neck_truth().joints[2].theta_offset) == pytest.approx(-90.0)


def test_kiwifruit_arm_reaches_every_dot_of_the_measurement_rig() -> None:
    # Seed 000: a 13 x 17 dot grid at 50 mm on plates 700, 800 and 900 mm high, about HOME.
    arm = kiwifruit_arm_nominal()
    home = arm.tool_points(np.zeros(3))[0]
    xs, ys = np.meshgrid(np.arange(-8, 9) * 0.05, np.arange(-6, 7) * 0.05)
    for height in (0.7, 0.8, 0.9):
        dots = np.c_[xs.ravel(), home[1] + ys.ravel(), np.full(xs.size, height)]
        result = arm.inverse_kinematics(dots)
        assert result.success.all(), [r for r in result.reasons if r][:3]


def test_rvm1_nominal_has_the_seed_ranges_and_reach() -> None:
    arm = rvm1_nominal()
    np.testing.assert_allclose(np.degrees(arm.upper - arm.lower), [300, 130, 110, 180, 360])
    assert arm.reach == pytest.approx(0.557)
    assert arm.joint_names == ("waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll")


def test_robonaut_arm_inverse_kinematics_reaches_sampled_workspace_points() -> None:
    arm = robonaut_arm_truth()
    q = np.random.default_rng(5).uniform(arm.lower, arm.upper, size=(40, 7))
    targets = arm.tool_points(q)
    result = arm.inverse_kinematics(targets)
    assert result.success.all(), [r for r in result.reasons if r][:3]
    np.testing.assert_allclose(arm.tool_points(result.q), targets, atol=1e-6)
    assert np.all(result.q >= arm.lower) and np.all(result.q <= arm.upper)
