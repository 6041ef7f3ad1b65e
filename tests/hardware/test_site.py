"""The site configuration names each module's adapters, with clear errors (site.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from calbench.errors import InvalidInputError
from calbench.hardware.protocols import Robot, StereoCamera
from calbench.hardware.site import load_site, open_module, parse_site

EXAMPLE = Path(__file__).with_name("site_example.toml")

SIM_MODULE = """
[[modules]]
id = "m1"
[modules.robot]
adapter = "sim"
preset = "rvm1"
[modules.camera]
adapter = "sim"
preset = "rvm1"
camera_scale = 0.1
"""


def test_the_example_file_lists_its_modules_with_adapters_and_settings() -> None:
    site = load_site(EXAMPLE)
    assert site.name == "glasshouse-3"
    assert [m.id for m in site.modules] == ["m1", "m2", "m3"]
    m1 = site.module("m1")
    assert (m1.robot.adapter, m1.camera.adapter) == ("rvm1-serial", "opencv-uvc")
    assert m1.robot.settings["port"] == "/dev/ttyUSB0"
    assert m1.camera.settings["width"] == 640
    assert site.module("m3").name == "m3"


def test_a_configured_sim_module_opens_as_robot_and_camera() -> None:
    from calbench.hardware.sim import reset_modules

    reset_modules()
    robot, camera = open_module(parse_site(SIM_MODULE).module("m1"))
    assert isinstance(robot, Robot) and isinstance(camera, StereoCamera)
    reset_modules()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[[modules]]\nid = 'm1'\n[modules.robot]\nadapter = 'sim'\n",
            r"modules\[0\]\.camera is missing",
        ),
        (
            SIM_MODULE.replace(
                'adapter = "sim"\npreset = "rvm1"\ncamera_scale', 'adapter = "usb"\ncamera_scale'
            ),
            r"modules\[0\]\.camera\.adapter 'usb' is not a known hardware adapter; known: .*sim",
        ),
        (
            SIM_MODULE.replace(
                'adapter = "sim"\npreset = "rvm1"\n[modules.camera]',
                'preset = "rvm1"\n[modules.camera]',
            ),
            r"modules\[0\]\.robot\.adapter is missing",
        ),
        (SIM_MODULE + SIM_MODULE, r"modules\[1\]\.id 'm1' is used twice"),
        (
            SIM_MODULE.replace('id = "m1"', 'id = "m1"\nport = 3'),
            r"modules\[0\] has unknown key\(s\) port",
        ),
        (SIM_MODULE.replace('id = "m1"', "id = 7"), r"modules\[0\]\.id must be a non-empty string"),
        ("[site]\nname = 'x'\n", "at least one"),
        ("[[modules]\nid = 1", r"not valid TOML.*line 1"),
    ],
    ids=[
        "no-camera",
        "unknown-adapter",
        "no-adapter",
        "duplicate-id",
        "stray-key",
        "bad-id",
        "no-modules",
        "toml-syntax",
    ],
)
def test_mistakes_are_reported_with_the_file_and_key(text, message) -> None:
    with pytest.raises(InvalidInputError, match=message):
        parse_site(text, source="site.toml")


def test_an_unknown_module_id_lists_the_ids() -> None:
    with pytest.raises(InvalidInputError, match="no module 'm9'; its modules: m1, m2, m3"):
        load_site(EXAMPLE).module("m9")


def test_a_missing_file_is_named(tmp_path) -> None:
    with pytest.raises(InvalidInputError, match="nope.toml"):
        load_site(tmp_path / "nope.toml")
