"""The one conformance suite every hardware adapter passes (FORMATS.md, adapter protocol).

A harness wraps an adapter together with what the suite cannot ask the protocol: where the
device itself says the arm is (`physical`), and how to pull its cable (`unplug`). The checks:

- a target outside the joint limits raises LimitError and the device did not move;
- a move reaches its target and blocks until there;
- `stop()` from another thread ends a long move early (HardwareError or return), short of
  the target;
- a capture gives uint8 (H, W, 3) images of `image_size` and increasing monotonic times;
- an unplugged robot or camera raises HardwareError within a few seconds, never hangs.

A new adapter joins by adding a harness factory to ROBOT_HARNESSES / CAMERA_HARNESSES (for
a fake of its device) in this file; test_conformance.py runs every check on every harness.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest
from hw_fakes import FakeCaptureFactory, FakeRVM1, open_fake_rvm1

from calbench.errors import CalbenchError, HardwareError, LimitError
from calbench.hardware import registry
from calbench.hardware.protocols import Robot, StereoCamera
from calbench.hardware.uvc import UVCStereoCamera

HANG_S = 8.0  # any call taking longer than this counts as a hang


@dataclass
class RobotHarness:
    robot: Robot
    physical: Callable[[], np.ndarray]  # the device's own joint state (rad)
    unplug: Callable[[], None]
    close: Callable[[], None] = lambda: None


@dataclass
class CameraHarness:
    camera: StereoCamera
    unplug: Callable[[], None]
    close: Callable[[], None] = lambda: None
    extra: dict = field(default_factory=dict)


def within(seconds: float, fn: Callable[[], object]) -> tuple[object, BaseException | None]:
    """Run fn in a thread; fail the test if it does not end within `seconds`."""
    out: dict = {}

    def target() -> None:
        try:
            out["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 (handed to the test)
            out["error"] = exc

    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(seconds)
    assert not th.is_alive(), f"the call did not return within {seconds} s (a hang)"
    return out.get("value"), out.get("error")


# -- harnesses -------------------------------------------------------------------------------
def rvm1_fake() -> RobotHarness:
    fake = FakeRVM1()
    robot = open_fake_rvm1(fake)
    robot.home()

    def close() -> None:
        robot.close()
        fake.close()

    return RobotHarness(robot, lambda: np.radians(fake.joints_deg), fake.unplug, close)


def sim_robot(preset: str) -> Callable[[], RobotHarness]:
    def make() -> RobotHarness:
        from calbench.hardware.sim import reset_modules

        reset_modules()
        robot = registry.open_adapter("sim", "robot", {"preset": preset, "seed": 11})
        robot.home()

        def close() -> None:
            robot.faults.clear()
            reset_modules()

        return RobotHarness(robot, lambda: robot.q_physical, robot.faults.mark_disconnected, close)

    return make


def uvc_fake() -> CameraHarness:
    factory = FakeCaptureFactory(size=(64, 48))
    camera = UVCStereoCamera(0, 1, width=64, height=48, timeout_s=0.5, open_capture=factory)
    return CameraHarness(camera, lambda: factory.opened[1].unplug(), camera.close)


def sim_camera(preset: str) -> Callable[[], CameraHarness]:
    def make() -> CameraHarness:
        from calbench.hardware.sim import reset_modules

        reset_modules()
        camera = registry.open_adapter("sim", "camera", {"preset": preset, "seed": 11,
                                                         "camera_scale": 0.1})  # fmt: skip

        def close() -> None:
            camera.faults.clear()
            reset_modules()

        return CameraHarness(camera, lambda: camera.faults.drop_frames(10**6), close)

    return make


def _sim_available() -> bool:
    try:
        registry.load_factory("sim")
    except CalbenchError:
        return False
    return True


ROBOT_HARNESSES: dict[str, Callable[[], RobotHarness]] = {"rvm1-serial/fake-pty": rvm1_fake}
CAMERA_HARNESSES: dict[str, Callable[[], CameraHarness]] = {"opencv-uvc/fake": uvc_fake}
if _sim_available():
    ROBOT_HARNESSES |= {"sim/rvm1": sim_robot("rvm1"), "sim/kiwifruit": sim_robot("kiwifruit")}
    CAMERA_HARNESSES |= {"sim/rvm1": sim_camera("rvm1"), "sim/kiwifruit": sim_camera("kiwifruit")}


# -- targets ---------------------------------------------------------------------------------
def _toward_middle(robot: Robot, q: np.ndarray, step: float) -> np.ndarray:
    """q moved by up to `step` rad per joint toward the side with more room (within limits)."""
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    room_up, room_down = hi - q, q - lo
    direction = np.where(room_up >= room_down, 1.0, -1.0)
    room = np.maximum(room_up, room_down)
    return q + direction * np.minimum(step, 0.9 * room)


# -- checks ----------------------------------------------------------------------------------
def check_robot_protocol(h: RobotHarness) -> None:
    robot = h.robot
    assert isinstance(robot, Robot)
    n = len(robot.joint_names)
    assert np.shape(robot.lower) == (n,) and np.shape(robot.upper) == (n,)
    assert np.all(np.asarray(robot.lower) <= np.asarray(robot.upper))
    q = robot.read_joints()
    assert q.shape == (n,) and np.all(np.isfinite(q))


def check_limits_refused_before_motion(h: RobotHarness) -> None:
    robot = h.robot
    q0, p0 = robot.read_joints(), h.physical()
    for i, name in enumerate(robot.joint_names):
        for bound, sign in ((robot.upper[i], 1.0), (robot.lower[i], -1.0)):
            if not np.isfinite(bound) or robot.lower[i] == robot.upper[i]:
                continue
            q = q0.copy()
            q[i] = bound + sign * 0.05
            with pytest.raises(LimitError, match=re.escape(name)):
                robot.move_to(q)
    np.testing.assert_array_equal(robot.read_joints(), q0)
    np.testing.assert_array_equal(h.physical(), p0)


def check_move_reaches_target(h: RobotHarness) -> None:
    robot = h.robot
    q = _toward_middle(robot, robot.read_joints(), 0.05)
    _, error = within(HANG_S, lambda: robot.move_to(q))
    assert error is None, error
    np.testing.assert_allclose(robot.read_joints(), q, atol=np.radians(0.1))


def check_stop_from_another_thread(h: RobotHarness) -> None:
    robot = h.robot
    q0 = robot.read_joints()
    far = _toward_middle(robot, q0, 1.0)
    outcome: dict = {}

    def move() -> None:
        try:
            robot.move_to(far)
            outcome["returned"] = True
        except HardwareError as exc:
            outcome["error"] = exc

    p0 = h.physical()
    th = threading.Thread(target=move, daemon=True)
    t0 = time.monotonic()
    th.start()
    while np.array_equal(h.physical(), p0) and time.monotonic() - t0 < HANG_S:
        time.sleep(0.005)  # stop once the arm is under way
    robot.stop()
    th.join(HANG_S)
    assert not th.is_alive(), "move_to did not end after stop()"
    assert "error" in outcome or "returned" in outcome
    assert time.monotonic() - t0 < HANG_S
    assert np.max(np.abs(robot.read_joints() - far)) > np.radians(1.0), "stop came too late"
    # the robot still works after a stop
    _, error = within(HANG_S, lambda: robot.move_to(q0))
    assert error is None, error


def check_robot_unplugged(h: RobotHarness) -> None:
    robot = h.robot
    q = _toward_middle(robot, robot.read_joints(), 0.05)
    h.unplug()
    _, error = within(HANG_S, lambda: robot.move_to(q))
    assert isinstance(error, HardwareError), f"expected HardwareError, got {error!r}"


def check_capture(h: CameraHarness) -> None:
    camera = h.camera
    assert isinstance(camera, StereoCamera)
    w, h_px = camera.image_size
    frames = [within(HANG_S, camera.capture)[0] for _ in range(3)]
    for frame in frames:
        for image in (frame.left, frame.right):
            assert image.dtype == np.uint8 and image.shape == (h_px, w, 3)
    times = [f.t for f in frames]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    assert abs(times[-1] - time.monotonic()) < HANG_S


def check_camera_unplugged(h: CameraHarness) -> None:
    h.unplug()
    _, error = within(HANG_S, h.camera.capture)
    assert isinstance(error, HardwareError), f"expected HardwareError, got {error!r}"
