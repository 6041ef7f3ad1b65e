"""The simulated Fixture's `present_board`: the board lands at the pose asked for, in either
camera's frame, through the plate's ball head; an unknown camera is refused."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, from_rotvec_t
from calbench.hardware.sim import build_modules
from calbench.hardware.sim.fixture import SimFixture


@pytest.mark.parametrize("camera", ["left", "right"])
def test_the_board_is_presented_at_the_pose_asked_for(camera: str) -> None:
    module = build_modules("kiwifruit", 3)["m1"]
    fixture = SimFixture(module, 3)
    fixture.mount("checkerboard", height=0.8)
    T_c_g = from_rotvec_t([0.3, -0.2, 0.1], [0.05, -0.02, 0.7])
    fixture.present_board(T_c_g, camera=camera)
    T_l_w, T_r_w = module.rig.T_c_w()
    got = compose(T_l_w if camera == "left" else T_r_w, module.plate.T_w_g())
    np.testing.assert_allclose(got, T_c_g, atol=1e-9)


def test_an_unknown_camera_is_refused_and_the_plate_stays() -> None:
    module = build_modules("kiwifruit", 3)["m1"]
    fixture = SimFixture(module, 3)
    fixture.mount("checkerboard", height=0.8)
    before = module.plate.T_w_g()
    with pytest.raises(InvalidInputError, match="a left and a right camera"):
        fixture.present_board(np.eye(4), camera="middle")
    np.testing.assert_array_equal(module.plate.T_w_g(), before)
