"""The `sim` adapter through the registry: roles, shared modules, presets, settings."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, invert
from calbench.hardware import registry
from calbench.hardware.protocols import Robot, StereoCamera
from calbench.hardware.sim import get_module, reset_modules
from calbench.vision.camera import project_points
from calbench.vision.detect import detect_chessboard
from calbench.vision.targets import Checkerboard


@pytest.fixture(autouse=True)
def _fresh_modules():
    reset_modules()
    yield
    reset_modules()


def test_robot_and_camera_of_one_module_share_it_and_see_its_plate() -> None:
    settings = {"preset": "kiwifruit", "seed": 3, "module": "m1", "speed_factor": 1e4}
    robot = registry.open_robot("sim", settings)
    camera = registry.open_camera("sim", settings)
    assert isinstance(robot, Robot) and isinstance(camera, StereoCamera)
    module = get_module("kiwifruit", 3, "m1")
    assert module.arm is robot and module.rig is camera
    frame = camera.capture()
    assert frame.left.shape == (400, 640, 3)
    board = Checkerboard()
    det = detect_chessboard(frame.right, board)
    assert det.found
    truth = module.truth()
    T_r_t = compose(invert(truth.T_w_r), module.plate.T_w_g())
    expected = project_points(truth.stereo.right, board.object_points(), T_r_t)
    assert np.abs(det.corners - expected).max() < 0.1


def test_a_rig_on_the_waist_turns_with_the_arm() -> None:
    robot = registry.open_robot("sim", {"preset": "rvm1", "speed_factor": 1e4})
    camera = registry.open_camera("sim", {"preset": "rvm1"})
    before = camera.T_w_r()
    q = robot.read_joints()
    q[0] += 0.3
    robot.move_to(q)
    turn = compose(invert(before), camera.T_w_r())
    assert np.degrees(np.arccos((np.trace(turn[:3, :3]) - 1) / 2)) == pytest.approx(
        np.degrees(0.3), abs=1e-6)


def test_harvester_modules_share_one_world_frame() -> None:
    m1, m3 = (get_module("harvester", 0, m) for m in ("m1", "m3"))
    shift = invert(m3.truth().T_b_w)[:3, 3] - invert(m1.truth().T_b_w)[:3, 3]
    assert shift[0] == pytest.approx(1.2, abs=0.02) and abs(shift[1]) < 0.02
    # Each rig sees its own module's plate.
    assert detect_chessboard(m3.rig.capture().right, Checkerboard()).found


def test_bad_role_preset_and_settings_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="roles 'robot' and 'camera'"):
        registry.load_factory("sim")("gripper", {})
    with pytest.raises(InvalidInputError, match="unknown simulator preset 'apple'"):
        registry.open_robot("sim", {"preset": "apple"})
    with pytest.raises(InvalidInputError, match="'seed'"):
        registry.open_robot("sim", {"seed": "zero"})
    with pytest.raises(InvalidInputError, match="has modules"):
        registry.open_camera("sim", {"preset": "kiwifruit", "module": "m2"})
    with pytest.raises(InvalidInputError, match="speed_factor"):
        registry.open_robot("sim", {"speed_factor": 0})
