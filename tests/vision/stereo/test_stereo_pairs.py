"""Left-right label consistency: pairs labelled half a turn apart are brought into agreement."""

from __future__ import annotations

import numpy as np

from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.stereo import (
    align_right_labels,
    board_pose,
    calibrate_stereo,
    stereo_views,
    target_symmetries,
)
from calbench.vision.targets import Checkerboard

CAM = CameraModel(np.array([[700.0, 0, 320], [0, 700.0, 240], [0, 0, 1]]), np.zeros(5), (640, 480))
T_R_L = from_rotvec_t([0.0, -0.02, 0.0], [-0.1, 0.0, 0.0])
BOARD = Checkerboard(9, 6, 0.03)


def test_pairs_labelled_half_a_turn_apart_are_realigned() -> None:
    rng = np.random.default_rng(0)
    obj = BOARD.object_points()
    flipped = {1, 4}
    L, R, obj_r = [], [], []
    for v in range(6):
        T = from_rotvec_t(rng.normal(0, 0.25, 3), [rng.normal(0, 0.03), 0.0, 0.9])
        L.append(project_points(CAM, obj, invert(T_R_L) @ T) + rng.normal(0, 0.2, (54, 2)))
        u_r = project_points(CAM, obj, T) + rng.normal(0, 0.2, (54, 2))
        R.append(u_r[::-1] if v in flipped else u_r)  # a detector starting at the other end
        obj_r.append(obj)
    aligned = align_right_labels([obj] * 6, L, obj_r, R, CAM, CAM, target_symmetries(9, 6))
    for v in range(6):
        expected = obj[::-1] if v in flipped else obj
        assert np.allclose(aligned[v], expected, atol=1e-12)
    # with the labels aligned (object points reordered like the right pixels), the rig is right
    views_l = [a[::-1] if v in flipped else a for v, a in enumerate(L)]
    res = calibrate_stereo(aligned, views_l, R, CAM, CAM)
    assert abs(res.baseline - 0.1) < 4 * res.std["baseline"]


def test_square_boards_have_four_symmetries() -> None:
    assert len(target_symmetries(7, 7)) == 4 and len(target_symmetries(9, 6)) == 2


def test_stereo_views_keep_pairs_found_in_both_and_points_seen_twice() -> None:
    rng = np.random.default_rng(1)
    obj = BOARD.object_points()
    found_l, found_r = [], []
    for v in range(4):
        T = from_rotvec_t(rng.normal(0, 0.25, 3), [rng.normal(0, 0.03), 0.0, 0.9])
        u_l = project_points(CAM, obj, invert(T_R_L) @ T)
        u_r = project_points(CAM, obj, T)
        found_l.append((obj[2:], u_l[2:]))  # the left camera missed points 0 and 1
        found_r.append((obj[::-1], u_r[::-1]) if v == 2 else (obj, u_r))
    found_r[1] = None  # not found in the right image of pair 1
    sv = stereo_views(found_l, found_r, CAM, CAM, target_symmetries(9, 6))
    assert sv.pairs == (0, 2, 3)
    for o, a, b in zip(sv.object_points, sv.image_points_l, sv.image_points_r, strict=True):
        assert len(o) == 52
        T_l_g = board_pose(CAM, o, a)
        T_r_g = board_pose(CAM, o, b)
        # consistent labels: every pair gives the same rig
        assert np.allclose(T_r_g @ invert(T_l_g), T_R_L, atol=1e-6)
