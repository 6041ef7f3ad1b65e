"""Injected faults: dropped frames, a robot that disconnects mid-move, a stuck joint."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import HardwareError
from calbench.hardware.sim import build_modules


def _module():
    return build_modules("robonaut", 0, speed_factor=100.0)["m1"]


def test_camera_drops_the_armed_number_of_frames_then_recovers() -> None:
    module = _module()
    module.faults.drop_frames(2)
    for _ in range(2):
        with pytest.raises(HardwareError, match="dropped a frame"):
            module.rig.capture()
    frame = module.rig.capture()
    assert frame.left.shape == (480, 640, 3) and frame.right.dtype == np.uint8


def test_robot_disconnects_part_way_and_stays_disconnected() -> None:
    module = _module()
    arm = module.arm
    start = arm.read_joints()
    goal = start.copy()
    goal[1] += 0.4
    module.faults.disconnect_mid_move(0.5)
    with pytest.raises(HardwareError, match="disconnected during a move"):
        arm.move_to(goal)
    np.testing.assert_allclose(arm.q_physical[1] - arm.encoder_offsets[1], start[1] + 0.2,
                               atol=1e-9)
    with pytest.raises(HardwareError, match="is disconnected"):
        arm.read_joints()
    with pytest.raises(HardwareError, match="is disconnected"):
        arm.move_to(start)
    module.faults.reconnect()
    arm.move_to(start)
    np.testing.assert_allclose(arm.read_joints(), start, atol=1e-12)


def test_stuck_joint_does_not_move_and_the_move_reports_it() -> None:
    module = _module()
    arm = module.arm
    start = arm.read_joints()
    goal = start + 0.1
    module.faults.stick_joint(3)
    with pytest.raises(HardwareError, match="elbow_pitch.*stuck"):
        arm.move_to(goal)
    reached = arm.read_joints()
    assert reached[3] == pytest.approx(start[3], abs=1e-12)
    np.testing.assert_allclose(np.delete(reached, 3), np.delete(goal, 3), atol=1e-12)
    module.faults.clear()
    arm.move_to(goal)
    np.testing.assert_allclose(arm.read_joints(), goal, atol=1e-12)
