"""Closed-loop hand-eye calibration with a neck chain (seed 001), and Experiment 3's protocol."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.robot.dh import DHChain
from calbench.robot.presets import (
    robonaut_arm_nominal,
    robonaut_arm_truth,
    robonaut_daily,
    robonaut_neck_nominal,
    robonaut_neck_truth,
)
from calbench.solve.closed_loop import train_and_hold_out
from calbench.solve.kinematic import KinematicDataset
from calbench.solve.kinematic_model import Layout, synthetic_dataset

SIGMA = 0.005
CHI3_MEAN = 1.5958  # mean of |n| for n ~ N(0, I_3)


def _closed(arm_truth, arm, neck_truth, neck, n: int, seed: int) -> KinematicDataset:
    rng = np.random.default_rng(seed)
    q = rng.uniform(arm.lower, arm.upper, (n, 7))
    c = rng.uniform(neck.lower, neck.upper, (n, 3))
    return synthetic_dataset(arm_truth, arm, q, sigma=SIGMA, rng=rng, camera_truth=neck_truth,
                             camera_nominal=neck, camera_joints=c)


def test_full_closed_loop_calibration_predicts_held_out_configurations() -> None:
    data = _closed(robonaut_arm_truth(), robonaut_arm_nominal(), robonaut_neck_truth(),
                   robonaut_neck_nominal(), 120, seed=0)
    report = train_and_hold_out(data, "full")
    result = report.result
    assert result.camera_chain is not None
    n_par = len({p.name for p in result.parameters})
    eq = 3 * 60
    assert result.fit.rms == pytest.approx(SIGMA * np.sqrt(3 * (eq - n_par) / eq), rel=0.15)
    # held-out error: the measurement noise plus the prediction error of n_par parameters
    expected = SIGMA * np.sqrt(3 + 3 * n_par / eq)
    assert report.held_out_after.fit.rms < 1.2 * expected
    assert report.held_out_before.fit.mean > 50 * report.held_out_after.fit.mean
    # the root frame is shared: the neck's first joint takes what the arm's fixes; the eye
    # frame's own row turns and slides along the neck pitch axis, like the pitch joint
    assert set(result.unidentifiable) == {
        "joints[5].d", "joints[6].theta_offset", "joints[6].d",
        "camera_chain.joints[0].d", "camera_chain.joints[0].a", "camera_chain.joints[0].alpha",
        "camera_chain.joints[2].theta_offset", "camera_chain.joints[2].d"}


def test_daily_calibration_recovers_joint_offsets_of_arm_and_neck() -> None:
    # Experiment 3: Table 2 geometry, the encoders of Table 3's day; 150 configurations,
    # train on the first 75, test on the other 75
    arm_day, neck_day = robonaut_daily(3)
    data = _closed(arm_day, robonaut_arm_truth(), neck_day, robonaut_neck_truth(), 150, seed=1)
    report = train_and_hold_out(data, "daily")
    result = report.result
    assert result.variant == "offsets"
    assert result.fit.n == 75 and report.held_out_after.fit.n == 75
    # the neck's eye row is fixed (lower == upper): it has no encoder, so no daily offset
    assert "camera_chain.joints[2].theta_offset" not in [p.name for p in result.parameters]
    assert result.unidentifiable == ()
    truth = {f"joints[{i}].theta_offset": arm_day.parameters[4 * i] for i in range(7)}
    # the eye row turns about the pitch axis: the pitch offset takes the eye row's change too
    eye_change = neck_day.parameters[8] - robonaut_neck_truth().parameters[8]
    truth["camera_chain.joints[0].theta_offset"] = neck_day.parameters[0]
    truth["camera_chain.joints[1].theta_offset"] = neck_day.parameters[4] + eye_change
    for p in result.parameters:
        assert abs(p.estimate - truth[p.name]) < 4 * p.std, p
    assert report.held_out_after.fit.mean == pytest.approx(CHI3_MEAN * SIGMA, rel=0.15)
    assert report.train_before.fit.mean > 5 * report.train_after.fit.mean


def test_training_set_must_be_a_proper_subset() -> None:
    data = _closed(robonaut_arm_truth(), robonaut_arm_truth(), robonaut_neck_truth(),
                   robonaut_neck_truth(), 20, seed=2)
    with pytest.raises(InvalidInputError, match="proper, non-empty subset of the 20"):
        train_and_hold_out(data, train=np.arange(20))


def test_a_camera_chain_with_a_base_pose_is_refused() -> None:
    data = _closed(robonaut_arm_truth(), robonaut_arm_truth(), robonaut_neck_truth(),
                   robonaut_neck_truth(), 10, seed=3)
    T = np.eye(4)
    T[0, 3] = 0.1
    with pytest.raises(InvalidInputError, match="share the root frame"):
        KinematicDataset(robot=data.robot, joints=data.joints, points=data.points,
                         T_m_b=T, camera_chain=data.camera_chain,
                         camera_joints=data.camera_joints)


@pytest.mark.parametrize("convention", ["modified", "standard"])
def test_analytic_jacobian_of_the_closed_loop_matches_finite_differences(
    convention, assert_jacobian_matches_finite_differences
) -> None:
    neck = robonaut_neck_truth()
    neck = DHChain(neck.name, neck.joints, convention, neck.tool)
    data = _closed(robonaut_arm_truth(), robonaut_arm_truth(), neck, neck, 8, seed=4)
    layout = Layout(data, np.eye(4))
    rng = np.random.default_rng(5)
    x = rng.normal(0.0, 0.01, len(layout.candidates))
    assert_jacobian_matches_finite_differences(layout, x)
