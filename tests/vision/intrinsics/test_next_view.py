"""Next best view (vision/intrinsics/next_view.py): the hint's predicted figure is the
Cramér-Rao projection std with the hinted view added, the board stays in view, and following
the hint reaches the projection uncertainty of 20 random views with far fewer views.

Bounds: bench/bench_next_view.py measured 6-10 hinted views (median 8, 3 of them random to
start with) against 17-28 random ones over 10 runs; the test allows 12, the bench's worst plus
two, over 3 runs."""

from __future__ import annotations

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
