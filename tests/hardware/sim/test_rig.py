"""The simulated stereo rig: rendered views agree with the true cameras and calibrate back."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.geometry.se3 import compose, invert
from calbench.hardware.sim import build_modules
from calbench.hardware.sim.views import board_views
from calbench.vision.camera import project_points
from calbench.vision.detect import detect_chessboard
from calbench.vision.intrinsics import calibrate_intrinsics
from calbench.vision.targets import Checkerboard

BOARD = Checkerboard()


@pytest.fixture
def module():
    """A fresh module per test, so that no test sees another's state (~1 ms to build)."""
    return build_modules("robonaut", 0)["m1"]


def _detections(module, camera, views):
    found = []
    for T_c_g in views:
        det = detect_chessboard(module.rig.target_image(camera, BOARD, T_c_g), BOARD)
        assert det.found, det.reason
        found.append((T_c_g, det.corners))
    return found


def test_rendered_corners_agree_with_the_true_projection_to_a_tenth_of_a_pixel(module) -> None:
    camera = module.spec.rig.left
    views = board_views(camera, BOARD, 3, np.random.default_rng(1), distance=(0.75, 1.2))
    for T_c_g, corners in _detections(module, camera, views):
        truth = project_points(camera, BOARD.object_points(), T_c_g)
        assert np.abs(corners - truth).max() < 0.1


def test_intrinsics_from_simulated_views_recover_the_true_camera(module) -> None:
    camera = module.spec.rig.right
    views = board_views(camera, BOARD, 12, np.random.default_rng(2), distance=(0.75, 1.2))
    found = _detections(module, camera, views)
    result = calibrate_intrinsics([BOARD.object_points()] * len(found), [c for _, c in found],
                                  camera.image_size)
    got, want = result.camera, camera
    for name in ("fx", "fy", "cx", "cy"):
        assert abs(getattr(got, name) - getattr(want, name)) < 4 * result.std[name], name
    k1_std = result.std["dist"][0]
    assert abs(got.dist[0] - want.dist[0]) < 4 * k1_std


def test_left_and_right_images_follow_the_rig_extrinsics(module) -> None:
    rig = module.spec.rig
    T_r_g = board_views(rig.right, BOARD, 1, np.random.default_rng(3), distance=(0.8, 1.1),
                        also_seen_by=[(rig.left, invert(rig.T_r_l))])[0]
    T_w_g = compose(module.rig.T_w_r(), T_r_g)
    left, right = module.rig.render_target_pair(BOARD, T_w_g)
    for camera, image, T in ((rig.left, left, compose(invert(rig.T_r_l), T_r_g)),
                             (rig.right, right, T_r_g)):
        det = detect_chessboard(image, BOARD)
        assert det.found
        assert np.abs(det.corners - project_points(camera, BOARD.object_points(), T)).max() < 0.1
