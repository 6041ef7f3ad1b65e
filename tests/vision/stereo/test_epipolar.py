"""Epipolar geometry (seed 000 Eq. 10-12): F of a rig, the 8-point fit, E and its decomposition,
checked against the rig that made the data and against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import DegenerateDataError
from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle, transform_points
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.stereo import (
    decompose_essential,
    epipolar_errors,
    essential_from_fundamental,
    fundamental_8point,
    fundamental_from_rig,
    ideal_pixels,
)

K = np.array([[800.0, 0.0, 320.0], [0.0, 805.0, 240.0], [0.0, 0.0, 1.0]])
LEFT = CameraModel(K=K, dist=np.zeros(5), image_size=(640, 480))
RIGHT = CameraModel(K=K * [[1.01], [1.01], [1]], dist=np.zeros(5), image_size=(640, 480))
T_R_L = from_rotvec_t([0.01, -0.02, 0.005], [-0.15, 0.002, 0.003])


def _matches(rng: np.random.Generator, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (n, 2) of random points 1-3 m before the rig, in the left and right images."""
    p_r = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(1.0, 3.0, n)])
    p_l = transform_points(invert(T_R_L), p_r)
    return project_points(LEFT, p_l), project_points(RIGHT, p_r)


def test_rig_fundamental_satisfies_the_seed_convention() -> None:
    q_l, q_r = _matches(np.random.default_rng(0))
    F, E = fundamental_from_rig(LEFT, RIGHT, T_R_L)
    assert np.max(epipolar_errors(F, q_l, q_r)) < 1e-9
    assert np.allclose(np.linalg.svd(E, compute_uv=False), [0.15013, 0.15013, 0.0], atol=1e-4)


def test_eight_point_recovers_the_rig_fundamental_and_agrees_with_opencv() -> None:
    rng = np.random.default_rng(1)
    q_l, q_r = _matches(rng)
    fit = fundamental_8point(q_l, q_r)
    F_true, _ = fundamental_from_rig(LEFT, RIGHT, T_R_L)
    F_true /= np.linalg.norm(F_true)
    assert min(np.linalg.norm(fit.F - F_true), np.linalg.norm(fit.F + F_true)) < 1e-8
    # OpenCV's F maps right to left in its own convention: x_r'^T F_cv x_l' = 0 with (l, r)
    F_cv, _ = cv2.findFundamentalMat(q_r, q_l, cv2.FM_8POINT)
    F_cv /= np.linalg.norm(F_cv)
    assert min(np.linalg.norm(fit.F - F_cv), np.linalg.norm(fit.F + F_cv)) < 1e-6


def test_ransac_rejects_gross_mismatches() -> None:
    rng = np.random.default_rng(2)
    q_l, q_r = _matches(rng, 80)
    q_r[:8] += rng.uniform(30, 60, (8, 2))
    fit = fundamental_8point(q_l, q_r, ransac=True, threshold_px=0.5)
    assert not fit.inliers[:8].any() and fit.inliers[8:].all()
    assert np.max(epipolar_errors(fit.F, q_l[8:], q_r[8:])) < 1e-6


def test_essential_decomposition_gives_the_rig_pose_up_to_scale() -> None:
    q_l, q_r = _matches(np.random.default_rng(3))
    F = fundamental_8point(q_l, q_r).F
    E = essential_from_fundamental(F, LEFT.K, RIGHT.K)
    x_l = (ideal_pixels(LEFT, q_l) - K[:2, 2]) / np.diag(K)[:2]
    x_r = (ideal_pixels(RIGHT, q_r) - RIGHT.K[:2, 2]) / np.diag(RIGHT.K)[:2]
    T, n_front = decompose_essential(E, x_l, x_r)
    assert n_front == len(q_l)
    assert float(rotation_angle(T[:3, :3] @ T_R_L[:3, :3].T)) < 1e-8
    t_true = T_R_L[:3, 3] / np.linalg.norm(T_R_L[:3, 3])
    assert np.allclose(T[:3, 3], t_true, atol=1e-8)


def test_too_few_matches_are_refused() -> None:
    q_l, q_r = _matches(np.random.default_rng(4), 7)
    with pytest.raises(DegenerateDataError, match="needs >= 8 matches, got 7"):
        fundamental_8point(q_l, q_r)
