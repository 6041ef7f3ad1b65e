"""The kiwifruit arm (seed 000 Eq. 18): HOME pose, the four-bar against plane geometry,
analytic Jacobians against finite differences, inverse kinematics and its failures."""

from __future__ import annotations

import re

import numpy as np
import pytest

from calbench.errors import InvalidInputError, LimitError
from calbench.robot.kiwifruit import PARAMETER_NAMES, KiwifruitArm, four_bar_angle
from calbench.robot.model import KinematicArm
from calbench.robot.presets import kiwifruit_arm_nominal


def perturbed_arm(seed: int = 0) -> KiwifruitArm:
    """The nominal arm with mm-level length errors, offsets and geometric variations."""
    arm = kiwifruit_arm_nominal()
    rng = np.random.default_rng(seed)
    return arm.with_parameters(arm.parameters + rng.normal(0.0, 0.003, len(PARAMETER_NAMES)))


def test_home_pose_has_link_3_horizontal_and_the_gripper_upright() -> None:
    arm = kiwifruit_arm_nominal()
    p = arm.parameter_dict
    np.testing.assert_allclose(
        arm.tool_points([0, 0, 0]), [[0, p["l3"], p["l1"] + p["l2"]]], atol=1e-15
    )
    assert np.degrees(arm.gripper_angles([0, 0, 0]))[0] == pytest.approx(90.0)
    frame = arm.link_transforms([0, 0, 0])[0]
    np.testing.assert_allclose(frame[:3, 2], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(frame[:3, :3].T @ frame[:3, :3], np.eye(3), atol=1e-12)
    assert isinstance(arm, KinematicArm)


def test_parallelogram_linkage_makes_link_3_follow_motor_3_alone() -> None:
    arm = kiwifruit_arm_nominal()
    q = np.array([[0.0, -0.3, 0.2], [0.5, 0.4, 0.2], [-1.0, 0.0, 0.2]])
    p = arm.parameter_dict
    z_rel = arm.tool_points(q)[:, 2] - p["l1"] - p["l2"] * np.cos(q[:, 1])
    np.testing.assert_allclose(z_rel, p["l3"] * np.sin(-0.2), atol=1e-12)


def test_four_bar_angle_closes_the_linkage_in_plane_geometry() -> None:
    a, b, c, link = 0.07, 0.58, 0.09, 0.6
    for t2, t3 in [(0.2, -1.4), (-0.3, -2.0), (0.5, -0.9)]:
        phi = four_bar_angle(np.array([t2 - t3]), a, b, c, link).phi[0]
        elbow = link * np.array([np.sin(t2), np.cos(t2)])
        crank = a * np.array([np.sin(t3), np.cos(t3)])
        # Rocker tip: from the elbow, phi away from the elbow->shoulder line, on the crank's side.
        back = -elbow / link
        arm_to_crank = crank - elbow
        turn = np.sign(back[0] * arm_to_crank[1] - back[1] * arm_to_crank[0])
        rot = np.array([[np.cos(phi), -turn * np.sin(phi)], [turn * np.sin(phi), np.cos(phi)]])
        rocker = elbow + c * rot @ back
        assert np.linalg.norm(rocker - crank) == pytest.approx(b, abs=1e-12)


@pytest.mark.parametrize("seed", [None, 1])
def test_jacobians_match_central_differences(seed: int | None, central_diff) -> None:
    arm = kiwifruit_arm_nominal() if seed is None else perturbed_arm(seed)
    q = np.random.default_rng(2).uniform(arm.lower, arm.upper, size=(12, 3))
    numeric = central_diff(lambda p: arm.with_parameters(p).tool_points(q), arm.parameters, 1e-7)
    analytic = arm.tool_jacobian_parameters(q)
    scale = np.abs(analytic).max(axis=(0, 1)) + 1e-3
    assert np.all(np.abs(analytic - numeric).max(axis=(0, 1)) / scale < 1e-7)
    for name in ("a3", "b3", "c3"):
        assert not analytic[:, :, PARAMETER_NAMES.index(name)].any()
    numeric_q = np.stack([central_diff(arm.tool_points, row, 1e-6)[0] for row in q])
    np.testing.assert_allclose(arm.tool_jacobian_joints(q), numeric_q, atol=1e-8)


@pytest.mark.parametrize("seed", [None, 3])
def test_inverse_kinematics_round_trip(seed: int | None) -> None:
    arm = kiwifruit_arm_nominal() if seed is None else perturbed_arm(seed)
    q = np.random.default_rng(4).uniform(arm.lower, arm.upper, size=(40, 3))
    result = arm.inverse_kinematics(arm.tool_points(q))
    assert result.success.all(), result.reasons
    np.testing.assert_allclose(result.q, q, atol=1e-9)
    np.testing.assert_allclose(arm.tool_points(result.q), arm.tool_points(q), atol=1e-9)


def test_inverse_kinematics_names_the_reach_and_the_joint() -> None:
    arm = kiwifruit_arm_nominal()
    result = arm.inverse_kinematics([[0.0, 0.5, 2.5], [0.0, -0.6, 0.8], [0.0, 1.15, 0.6]])
    assert not result.success.any()
    assert "outside the 0-1200 mm reach of links 2 and 3" in result.reasons[0]
    assert re.match(
        r"theta1 would need -?180\.0 deg, outside \[-90\.0, 90\.0\] deg", result.reasons[1]
    )
    assert result.reasons[2].startswith("theta2 would need")
    assert np.all(result.q >= arm.lower) and np.all(result.q <= arm.upper)
    with pytest.raises(LimitError, match="target 0: point is"):
        result.raise_for_failure()


def test_bad_parameters_are_refused() -> None:
    arm = kiwifruit_arm_nominal()
    with pytest.raises(InvalidInputError, match="15 finite parameters"):
        arm.with_parameters(np.ones(14))
    with pytest.raises(InvalidInputError, match=r"lacks parameters \['g3'\]"):
        KiwifruitArm.from_parameters(
            "k", {n: 0.1 for n in PARAMETER_NAMES if n != "g3"}, arm.lower, arm.upper
        )
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        arm.tool_points(np.zeros((2, 4)))
    short_rocker = arm.parameters
    short_rocker[PARAMETER_NAMES.index("c2")] = 0.05  # |b2 - c2| > l2 - a2: folds cannot close
    with pytest.raises(InvalidInputError, match=r"configuration 1: the four-bar linkage .* close"):
        arm.with_parameters(short_rocker).tool_points([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]])
