"""Next best view (vision/intrinsics/next_view.py): the hint's predicted figure is the
Cramér-Rao projection std with the hinted view added, the board stays in view, and following
the hint reaches the projection uncertainty of 20 random views with far fewer views.

Bounds: bench/bench_next_view.py measured 6-10 hinted views (median 8, 3 of them random to
start with) against 17-28 random ones over 10 runs; the test allows 12, the bench's worst plus
two, over 3 runs."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.intrinsics import (
    candidate_poses,
    cramer_rao_covariance,
    next_best_view,
    projection_std,
)
from calbench.vision.targets import Checkerboard

BOARD = Checkerboard()
CAMERA = CameraModel(np.array([[1400.0, 0, 962.0], [0, 1400.0, 597.0], [0, 0, 1]]),
                     [-0.25, 0.1, 0.001, -0.0005, 0.0], (1920, 1200))  # fmt: skip
DISTANCE = 1.9


def rms_std(Ts: list[np.ndarray], distance: float = DISTANCE) -> float:
    C = cramer_rao_covariance(CAMERA, Ts, [BOARD.object_points()] * len(Ts))
    return float(np.sqrt(np.mean(projection_std(CAMERA, C, distance) ** 2)))


def test_the_principal_point_alone_moves_every_pixel_by_its_std() -> None:
    C = np.zeros((9, 9))
    C[2, 2] = 4.0  # var cx = 4 px^2: every projection moves by 2 px
    np.testing.assert_allclose(projection_std(CAMERA, C, 1.0), 2.0, rtol=1e-9)


def test_the_hint_predicts_the_floor_with_its_view_added_and_keeps_the_board_in_view() -> None:
    obj = BOARD.object_points()
    Ts = candidate_poses(CAMERA, obj, DISTANCE, 4, np.random.default_rng(1))
    hint = next_best_view(CAMERA, Ts, obj)
    depth = float(np.median([(T[:3, :3] @ obj.mean(axis=0) + T[:3, 3])[2] for T in Ts]))
    assert hint.predicted_px == pytest.approx(rms_std([*Ts, hint.T_c_g], depth), rel=1e-6)
    assert hint.current_px == pytest.approx(rms_std(Ts, depth), rel=1e-6)
    assert hint.predicted_px < hint.current_px
    uv = project_points(CAMERA, obj, hint.T_c_g)
    assert uv.min() > 0 and uv[:, 0].max() < 1920 and uv[:, 1].max() < 1200
    assert 0 <= hint.tilt_rad <= np.radians(45) + 1e-9
    assert np.linalg.norm(hint.tilt_axis) == pytest.approx(1.0)


def test_following_the_hint_reaches_twenty_random_views_sooner() -> None:
    obj = BOARD.object_points()
    floor = np.median([rms_std(candidate_poses(CAMERA, obj, DISTANCE, 20,
                                               np.random.default_rng(100 + d)))
                       for d in range(5)])  # fmt: skip
    needed = []
    for d in range(3):
        Ts = candidate_poses(CAMERA, obj, DISTANCE, 3, np.random.default_rng(200 + d))
        while rms_std(Ts) > floor and len(Ts) < 20:
            Ts.append(next_best_view(CAMERA, Ts, obj, seed=len(Ts) + 1000 * d).T_c_g)
        needed.append(len(Ts))
    assert max(needed) <= 12, needed


def test_a_hint_needs_a_view() -> None:
    with pytest.raises(InvalidInputError, match="at least one view"):
        next_best_view(CAMERA, [], BOARD.object_points())


def test_candidates_keep_the_printed_board_inside_every_camera_and_short_of_the_fold() -> None:
    # a barrel lens whose polynomial stops growing near the image's corners: rays beyond
    # that fold project back inside the image, at the pixel of a ray nearer the axis
    barrel = CameraModel(CAMERA.K, [-0.35, 0.03, 0.0, 0.0, 0.0], (1920, 1200))
    right = CameraModel(CAMERA.K, [-0.25, 0.1, 0.0, 0.0, 0.0], (1920, 1200))
    T_r_l = np.eye(4)
    T_r_l[0, 3] = -0.12
    w, h = BOARD.extent
    corners = np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]]) / 2
    t = np.linspace(0.0, 1.0, 20)[:, None]
    edge = np.vstack([corners[i] + t * (corners[(i + 1) % 4] - corners[i]) for i in range(4)])
    stop = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    alone = candidate_poses(barrel, BOARD.object_points(), 0.8, 100, np.random.default_rng(3),
                            outline=corners)  # fmt: skip
    both = candidate_poses(barrel, BOARD.object_points(), 0.8, 100, np.random.default_rng(3),
                           outline=corners, also_seen_by=[(right, T_r_l)])  # fmt: skip
    assert len(alone) == len(both) == 100
    for cam, T_c in [(barrel, T) for T in alone + both] + [(right, T_r_l @ T) for T in both]:
        p = edge @ T_c[:3, :3].T + T_c[:3, 3]
        uv = project_points(cam, p)
        assert (uv > 0).all() and (uv[:, 0] < 1920).all() and (uv[:, 1] < 1200).all()
        # each pixel of the board's edge is the image of its own ray (no fold): 22 of these
        # 100 poses were not when only the pixels were checked
        xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist,
                                 criteria=stop).reshape(-1, 2)  # fmt: skip
        np.testing.assert_allclose(xy, p[:, :2] / p[:, 2:], atol=1e-3)
