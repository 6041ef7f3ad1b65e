"""DH chains: forward kinematics against a slow 4x4 chain, analytic Jacobians against finite
differences, damped-least-squares inverse kinematics and its failures."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError, LimitError
from calbench.robot.dh import DHChain, DHJoint
from calbench.robot.model import ArmModel, KinematicArm, check_joint_limits


def random_chain(convention: str, n: int = 7, seed: int = 0, limit: float = np.inf) -> DHChain:
    rng = np.random.default_rng(seed)
    joints = tuple(
        DHJoint(f"j{i}", *rng.normal(0.0, [1.0, 0.3, 0.3, 1.0]), lower=-limit, upper=limit)
        for i in range(n)
    )
    return DHChain("random", joints, convention, rng.normal(0.0, 0.1, 3))


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_forward_matches_slow_4x4_chain(convention: str, slow_dh) -> None:
    chain = random_chain(convention)
    q = np.random.default_rng(1).normal(size=(20, 7))
    rows = [(j.theta_offset, j.d, j.a, j.alpha) for j in chain.joints]
    slow = slow_dh(rows, convention, q)
    np.testing.assert_allclose(chain.link_transforms(q), slow, atol=1e-13)
    expected_tool = slow[:, :3, :3] @ chain.tool + slow[:, :3, 3]
    np.testing.assert_allclose(chain.tool_points(q), expected_tool, atol=1e-13)
    frames = chain.frame_transforms(q)
    np.testing.assert_allclose(frames[-1], slow, atol=1e-13)
    np.testing.assert_allclose(frames[0], np.broadcast_to(np.eye(4), (20, 4, 4)))


def test_standard_planar_two_link_matches_closed_form() -> None:
    chain = DHChain("planar", (DHJoint("a", 0, 0, 0.7, 0), DHJoint("b", 0, 0, 0.4, 0)), "standard")
    q = np.array([[0.3, -1.1], [2.0, 0.5]])
    x = 0.7 * np.cos(q[:, 0]) + 0.4 * np.cos(q.sum(axis=1))
    y = 0.7 * np.sin(q[:, 0]) + 0.4 * np.sin(q.sum(axis=1))
    np.testing.assert_allclose(chain.tool_points(q), np.c_[x, y, np.zeros(2)], atol=1e-15)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_parameter_jacobian_matches_central_differences(convention: str, central_diff) -> None:
    chain = random_chain(convention)
    q = np.random.default_rng(2).normal(size=(6, 7))
    numeric = central_diff(
        lambda p: chain.with_parameters(p).tool_points(q), chain.parameters, 1e-6
    )
    analytic = chain.tool_jacobian_parameters(q)
    assert analytic.shape == (6, 3, 31)
    np.testing.assert_allclose(analytic, numeric, atol=1e-8)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_joint_jacobian_matches_central_differences(convention: str, central_diff) -> None:
    chain = random_chain(convention)
    q = np.random.default_rng(3).normal(size=(5, 7))
    numeric = np.stack(
        [central_diff(lambda qi, r=r: chain.tool_points(qi), q[r], 1e-6)[0] for r in range(5)]
    )
    analytic = chain.tool_jacobian_joints(q)
    assert analytic.shape == (5, 3, 7)
    np.testing.assert_allclose(analytic, numeric, atol=1e-8)
    x, jac = chain.tool_points_and_jacobian_joints(q)
    np.testing.assert_allclose(x, chain.tool_points(q))
    np.testing.assert_allclose(jac, analytic)


def test_parameter_vector_names_offsets_and_round_trip() -> None:
    chain = random_chain("modified", n=3)
    assert chain.parameter_names[:5] == (
        "joints[0].theta_offset",
        "joints[0].d",
        "joints[0].a",
        "joints[0].alpha",
        "joints[1].theta_offset",
    )
    assert chain.parameter_names[-3:] == ("tool[0]", "tool[1]", "tool[2]")
    names = [chain.parameter_names[i] for i in chain.offset_parameter_indices]
    assert names == ["joints[0].theta_offset", "joints[1].theta_offset", "joints[2].theta_offset"]
    p = chain.parameters + 0.01
    moved = chain.with_parameters(p)
    np.testing.assert_array_equal(moved.parameters, p)
    assert moved.joints[1].d == pytest.approx(chain.joints[1].d + 0.01)
    assert moved != chain and chain.with_parameters(chain.parameters) == chain
    assert isinstance(chain, ArmModel) and isinstance(chain, KinematicArm)
    with pytest.raises(InvalidInputError, match="15 parameters"):
        chain.with_parameters(p[:-1])


def test_bad_joint_arrays_are_refused_with_the_expected_shape() -> None:
    chain = random_chain("standard", n=3)
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        chain.tool_points(np.zeros((4, 2)))
    with pytest.raises(InvalidInputError, match="NaN"):
        chain.tool_points([0.0, np.nan, 0.0])
    with pytest.raises(InvalidInputError, match="convention"):
        DHChain("x", chain.joints, "craig")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="limits"):
        DHJoint("bad", 0, 0, 0, 0, lower=1.0, upper=-1.0)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_inverse_kinematics_round_trip_inside_limits(convention: str) -> None:
    chain = random_chain(convention, limit=2.0, seed=4)
    rng = np.random.default_rng(5)
    truth = rng.uniform(-1.8, 1.8, size=(10, 7))
    targets = chain.tool_points(truth)
    result = chain.inverse_kinematics(targets)
    assert result.success.all(), result.reasons
    np.testing.assert_allclose(chain.tool_points(result.q), targets, atol=1e-6)
    assert np.all(result.q >= -2.0) and np.all(result.q <= 2.0)
    assert result.reasons == (None,) * 10


def test_inverse_kinematics_names_the_reach_and_the_limited_joint() -> None:
    planar = DHChain(
        "planar",
        (DHJoint("shoulder", 0, 0, 0.5, 0, -0.5, 0.5), DHJoint("elbow", 0, 0, 0.5, 0, 0.0, 1.0)),
        "standard",
    )
    far, behind = [2.0, 0.0, 0.0], [-0.6, 0.1, 0.0]
    result = planar.inverse_kinematics([far, behind])
    assert not result.success.any()
    assert "beyond the 1000 mm reach" in result.reasons[0]
    assert "shoulder at its" in result.reasons[1]
    assert np.all(result.q >= planar.lower) and np.all(result.q <= planar.upper)
    ok, reasons = planar.reachability([[0.9, 0.2, 0.0]])
    assert ok[0] and reasons == (None,)
    with pytest.raises(LimitError, match="target 0: point is 2000 mm"):
        result.raise_for_failure()


def test_joint_limit_check_names_the_joint() -> None:
    chain = random_chain("modified", n=3, limit=1.0)
    with pytest.raises(LimitError, match=r"j1 would need 85\.9 deg, outside \[-57\.3, 57\.3\] deg"):
        check_joint_limits(chain, [0.0, 1.5, 0.0])
    np.testing.assert_array_equal(check_joint_limits(chain, [0.1, 0.2, 0.3]), [[0.1, 0.2, 0.3]])

