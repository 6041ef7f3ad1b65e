"""URDF export: read back by a real URDF parser (yourdfpy), forward kinematics to 1e-9 m."""

from __future__ import annotations

import io

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, transform_points
from calbench.io.urdf import rpy_from_matrix, urdf_string, write_urdf
from calbench.robot.dh import DHChain
from calbench.robot.presets import (
    kiwifruit_arm_nominal,
    robonaut_arm_nominal,
    robonaut_arm_truth,
    robonaut_neck_truth,
    rvm1_nominal,
)
from calbench.solve.kinematic import calibrate
from calbench.solve.kinematic_model import synthetic_dataset

yourdfpy = pytest.importorskip("yourdfpy")


def _load(text: str):
    return yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)


def _calibrated_robonaut() -> tuple[DHChain, np.ndarray]:
    rng = np.random.default_rng(2)
    nominal = robonaut_arm_nominal()
    q = rng.uniform(nominal.lower, nominal.upper, (60, 7))
    T = from_rotvec_t([0.1, -0.2, 0.3], [0.5, -0.2, 1.0])
    ds = synthetic_dataset(robonaut_arm_truth(), nominal, q, T_m_b=T,
                           sigma=0.002, rng=rng, prior=T)
    result = calibrate(ds, "full")
    assert isinstance(result.robot, DHChain)
    return result.robot, result.T_m_b


def _rvm1_with_offsets():
    arm = rvm1_nominal()
    p = arm.parameters.copy()
    p[3:] = np.random.default_rng(3).normal(0.0, 0.05, 5)
    return arm.with_parameters(p)


def _models():
    calibrated, _ = _calibrated_robonaut()
    standard = DHChain("standard-dh", calibrated.joints, "standard", calibrated.tool)
    return {"calibrated modified DH": calibrated, "standard DH": standard,
            "neck (a joint fixed by its limits)": robonaut_neck_truth(),
            "rvm1 with offsets": _rvm1_with_offsets()}


@pytest.mark.parametrize("which", ["calibrated modified DH", "standard DH",
                                   "neck (a joint fixed by its limits)", "rvm1 with offsets"])
def test_forward_kinematics_of_the_urdf_agree_to_1e_9(which: str) -> None:
    model = _models()[which]
    urdf = _load(urdf_string(model))
    assert urdf.actuated_joint_names == list(model.joint_names)
    rng = np.random.default_rng(4)
    lo, hi = np.clip(model.lower, -np.pi, np.pi), np.clip(model.upper, -np.pi, np.pi)
    last = f"link{len(model.joint_names)}"
    for q in rng.uniform(lo, hi, (100, len(lo))):
        urdf.update_cfg(dict(zip(model.joint_names, q, strict=True)))
        tool = urdf.get_transform("tool", "base_link")
        np.testing.assert_allclose(tool[:3, 3], model.tool_points(q[None])[0], atol=1e-9)
        np.testing.assert_allclose(urdf.get_transform(last, "base_link"),
                                   model.link_transforms(q[None])[0], atol=1e-9)


def test_a_root_link_carries_the_measurement_frame_and_limits_are_kept(tmp_path) -> None:
    robot, T_mb = _calibrated_robonaut()
    path = tmp_path / "arm.urdf"
    write_urdf(path, robot, root="camera", T_root_base=T_mb)
    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    q = np.full(7, 0.3)
    urdf.update_cfg(q)
    np.testing.assert_allclose(urdf.get_transform("tool", "camera")[:3, 3],
                               transform_points(T_mb, robot.tool_points(q[None]))[0], atol=1e-9)
    joint = urdf.joint_map[robot.joint_names[1]]
    assert joint.type == "revolute"
    assert joint.limit.lower == pytest.approx(robot.lower[1], abs=1e-15)
    unlimited = DHChain("free", tuple(type(j)(j.name, j.theta_offset, j.d, j.a, j.alpha)
                                      for j in robot.joints), "modified", robot.tool)
    assert _load(urdf_string(unlimited)).joint_map[robot.joint_names[0]].type == "continuous"


def test_rpy_reproduces_the_rotation_also_at_gimbal_lock() -> None:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    cases = [Rotation.random(random_state=rng).as_matrix() for _ in range(20)]
    cases += [Rotation.from_euler("xyz", [0.3, s * np.pi / 2, 0.0]).as_matrix() for s in (1, -1)]
    for R in cases:
        back = Rotation.from_euler("xyz", rpy_from_matrix(R)).as_matrix()
        np.testing.assert_allclose(back, R, atol=1e-12)


def test_the_kiwifruit_four_bar_arm_is_refused_with_the_reason() -> None:
    with pytest.raises(InvalidInputError, match="closed loops"):
        urdf_string(kiwifruit_arm_nominal())
