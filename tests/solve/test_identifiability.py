"""Identifiability: the dependent parameters of an arm are found and named automatically."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import DegenerateDataError
from calbench.robot.dh import DHChain
from calbench.robot.presets import robonaut_arm_nominal, robonaut_arm_truth
from calbench.solve.identifiability import cramer_rao_floor, identifiable_columns
from calbench.solve.kinematic import calibrate, evaluate
from calbench.solve.kinematic_model import synthetic_dataset


def _data(arm: DHChain, n: int = 60, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(arm.lower, arm.upper, (n, arm.n_joints))
    return synthetic_dataset(arm, arm, q, sigma=1e-4, rng=rng)


def test_dependent_and_zero_columns_are_dropped_in_priority_order() -> None:
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 12))
    J = np.column_stack([a, 1e3 * b, a - 2 * b, np.zeros(12), c, 1e-20 * c])
    ident = identifiable_columns(J)
    np.testing.assert_array_equal(ident.kept, [0, 1, 4])
    np.testing.assert_array_equal(ident.dropped, [2, 3, 5])
    assert ident.sine[2] < 1e-12
    # the earlier column of a dependent pair is the one kept
    np.testing.assert_array_equal(identifiable_columns(J[:, [2, 0, 1]]).kept, [0, 1])


def test_standard_dh_seven_dof_arm_has_31_of_37_identifiable() -> None:
    # ANCHORS.md: theta1 and d1 go to the base pose, theta7, d7, a7 and alpha7 to the tool
    arm = robonaut_arm_nominal()
    standard = DHChain("seven-dof-standard", arm.joints, "standard", arm.tool)
    result = calibrate(_data(standard), "full")
    assert set(result.unidentifiable) == {
        "joints[0].theta_offset", "joints[0].d", "joints[6].theta_offset", "joints[6].d",
        "joints[6].a", "joints[6].alpha"}
    assert len(result.parameters) == 31


def test_modified_dh_robonaut_arm_holds_its_first_joint_and_the_parallel_wrist_axes() -> None:
    # Modified DH puts a1, alpha1 before the first joint: the base pose absorbs all four
    # parameters of joint 1. Wrist pitch and wrist yaw are parallel (alpha7 = 0, seed 001
    # Table 1), so d6 and d7 both slide along one axis, like the tool point's z.
    result = calibrate(_data(robonaut_arm_nominal()), "full")
    assert set(result.unidentifiable) == {
        "joints[0].theta_offset", "joints[0].d", "joints[0].a", "joints[0].alpha",
        "joints[5].d", "joints[6].theta_offset", "joints[6].d"}
    assert len(result.parameters) == 30


def test_offsets_of_an_arm_are_all_identifiable() -> None:
    result = calibrate(_data(robonaut_arm_nominal()), "offsets")
    assert result.unidentifiable == ()
    assert len(result.parameters) == 7


def test_a_joint_that_never_moves_is_reported_as_missing_data() -> None:
    data = _data(robonaut_arm_nominal())
    joints = data.joints.copy()
    joints[:, 3] = 0.4
    frozen = synthetic_dataset(data.robot, data.robot, joints)
    with pytest.raises(DegenerateDataError, match="do not determine joints"):
        calibrate(frozen, "full")


def test_cramer_rao_floor_matches_the_monte_carlo_error_of_the_offsets_variant() -> None:
    rng = np.random.default_rng(7)
    arm, sigma = robonaut_arm_truth(), 0.005
    q = rng.uniform(arm.lower, arm.upper, (40, 7))
    held = synthetic_dataset(arm, arm, rng.uniform(arm.lower, arm.upper, (100, 7)))
    floor = cramer_rao_floor(synthetic_dataset(arm, arm, q), held, sigma, "offsets")
    # 7 offsets from 120 equations: the hat matrix has trace 7, so a held-out set drawn like
    # the training set sees about sigma * sqrt(3 * 7 / 120) = 2.1 mm (within ~10 % on 5 seeds)
    assert floor == pytest.approx(sigma * np.sqrt(21 / 120), rel=0.25)
    squared = [evaluate(calibrate(synthetic_dataset(arm, arm, q, sigma=sigma, rng=rng),
                                  "offsets"), held).fit.rms ** 2 for _ in range(40)]
    # each draw's squared error is about chi-square with 7 dof (relative std sqrt(2 / 7)):
    # over 40 draws the RMS has a relative std of about 0.04; 0.15 is over 3 of those
    assert np.sqrt(np.mean(squared)) == pytest.approx(floor, rel=0.15)
