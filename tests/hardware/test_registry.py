"""Adapters are found by name through the calbench.hardware entry points (registry.py)."""

from __future__ import annotations

import sys

import pytest

from calbench.errors import HardwareError, InvalidInputError
from calbench.hardware import registry
from calbench.hardware.protocols import Robot, StereoCamera


def test_the_shipped_adapters_are_registered_and_sim_is_always_there(monkeypatch) -> None:
    assert {"sim", "opencv-uvc", "rvm1-serial", "basler"} <= set(registry.adapter_names())
    monkeypatch.setattr(registry, "entry_points", lambda group: [])
    assert registry.adapter_names() == ["sim"]


def test_an_unknown_adapter_is_refused_listing_the_known_ones() -> None:
    with pytest.raises(InvalidInputError, match=r"unknown hardware adapter 'kuka'.*rvm1-serial"):
        registry.open_adapter("kuka", "robot", {})


def test_an_unknown_role_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="role"):
        registry.open_adapter("sim", "gripper", {})


def test_the_simulator_opens_as_robot_and_camera() -> None:
    from calbench.hardware.sim import reset_modules

    reset_modules()
    robot = registry.open_robot("sim", {"preset": "rvm1"})
    camera = registry.open_camera("sim", {"preset": "rvm1", "camera_scale": 0.1})
    assert isinstance(robot, Robot) and isinstance(camera, StereoCamera)
    reset_modules()


def test_a_factory_returning_the_wrong_kind_of_device_is_refused(monkeypatch) -> None:
    module = type(sys)("calbench_fake_adapter")
    module.open_adapter = lambda role, settings: object()
    monkeypatch.setitem(sys.modules, "calbench_fake_adapter", module)
    monkeypatch.setitem(registry._BUILTIN, "fake", "calbench_fake_adapter:open_adapter")
    with pytest.raises(HardwareError, match="does not implement the Robot protocol"):
        registry.open_adapter("fake", "robot", {})


def test_an_adapter_whose_module_cannot_be_imported_says_so(monkeypatch) -> None:
    monkeypatch.setitem(registry._BUILTIN, "ghost", "calbench_no_such_module:open_adapter")
    with pytest.raises(HardwareError, match="'ghost' cannot be loaded"):
        registry.open_adapter("ghost", "camera", {})


def test_adapters_refuse_the_role_they_do_not_offer() -> None:
    with pytest.raises(InvalidInputError, match="offers the role 'robot'"):
        registry.open_adapter("rvm1-serial", "camera", {})
    with pytest.raises(InvalidInputError, match="offers the role 'camera'"):
        registry.open_adapter("opencv-uvc", "robot", {})


def test_basler_without_pypylon_asks_for_the_extra(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pypylon", None)
    with pytest.raises(HardwareError, match=r"install calbench\[basler\]"):
        registry.open_adapter("basler", "camera", {"left": "1", "right": "2"})


def test_a_missing_or_malformed_setting_names_the_adapter_and_key() -> None:
    with pytest.raises(InvalidInputError, match="'rvm1-serial' needs the setting 'port'"):
        registry.open_adapter("rvm1-serial", "robot", {})
    with pytest.raises(InvalidInputError, match="'width' = 'wide'"):
        registry.open_adapter("opencv-uvc", "camera", {"width": "wide"})
