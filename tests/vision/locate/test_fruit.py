"""Fruit localisation: blobs in both images, left-right matching, 3D centres (seed 002)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.locate import locate_fruit
from calbench.vision.stereo import StereoRig, fit_parallel_focal

K = np.array([[822.0, 0, 320], [0, 822.0, 240], [0, 0, 1]])
CAM_L = CameraModel(K=K, dist=np.array([-0.05, 0.01, 0, 0, 0]), image_size=(640, 480))
CAM_R = CameraModel(
    K=K * [[1.005], [1.005], [1]], dist=np.array([-0.04, 0.01, 0, 0, 0]), image_size=(640, 480)
)
RIG = StereoRig(CAM_L, CAM_R, from_rotvec_t([0.002, -0.01, 0.001], [-0.08, 0.0005, 0.001]))
IDEAL = CameraModel(K=K, dist=np.zeros(5), image_size=(640, 480))
PARALLEL = StereoRig(IDEAL, IDEAL, from_rotvec_t([0, 0, 0], [-0.08, 0, 0]))
RIPE = (20, 25, 140)


def _draw(cam: CameraModel, T_c_r: np.ndarray, points_r: np.ndarray) -> np.ndarray:
    img = np.full((480, 640, 3), (40, 120, 45), np.uint8)
    uv = project_points(cam, points_r, T_c_r)
    z = (points_r @ T_c_r[:3, :3].T + T_c_r[:3, 3])[:, 2]
    for (u, v), d in zip(uv, z, strict=True):
        axes = (round(16 * cam.fx * 0.006 / d), round(16 * cam.fx * 0.025 / d))
        cv2.ellipse(
            img, (round(16 * u), round(16 * v)), axes, 0, 0, 360, RIPE, -1, cv2.LINE_AA, shift=4
        )
    return img


def _pair(rig: StereoRig, points_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _draw(rig.camera_l, invert(rig.T_r_l), points_r), _draw(
        rig.camera_r, np.eye(4), points_r
    )


FRUIT = np.array(
    [[-0.06, -0.04, 0.35], [0.03, 0.02, 0.45], [0.09, -0.05, 0.55], [-0.02, 0.06, 0.40]]
)


def test_rig_triangulation_recovers_fruit_centres() -> None:
    left, right = _pair(RIG, FRUIT)
    loc = locate_fruit(left, right, rig=RIG, pixel_std=0.1)
    assert len(loc.fruits) == 4 and not loc.unmatched_left and not loc.unmatched_right
    order = np.argsort(loc.points_r[:, 0])
    truth = FRUIT[np.argsort(FRUIT[:, 0])]
    err = loc.points_r[order] - truth
    # drawn ellipses stand for ellipsoids: centroids are within ~0.1 px (the pixel_std given)
    std = np.array([loc.fruits[i].std for i in order])
    assert np.all(np.abs(err) < 4 * std), err / std
    for f, (_, _, z) in zip(loc.fruits, loc.points_r, strict=True):
        # Z = f B / d with disparity std sqrt(2) pixel_std: std(Z) = Z^2 sqrt(2) 0.1 / (f B)
        assert f.std[2] == pytest.approx(z**2 * np.sqrt(2) * 0.1 / (822.0 * 0.08), rel=0.1)
        assert f.epipolar_px < 0.5


def test_simple_model_on_a_parallel_rig_matches_the_truth() -> None:
    Z = np.arange(0.30, 0.601, 0.01)
    P = np.column_stack([np.zeros_like(Z), np.zeros_like(Z), Z])
    d = project_points(IDEAL, P)[:, 0] - project_points(IDEAL, P, PARALLEL.T_r_l)[:, 0]
    model = fit_parallel_focal(Z, d, 0.08, principal_point=(320, 240))
    points_r = FRUIT
    left, right = _pair(PARALLEL, points_r)
    loc = locate_fruit(left, right, simple=model)
    assert len(loc.fruits) == 4
    found = loc.points_r[np.argsort(loc.points_r[:, 0])]
    # the simple model reports the left-camera point shifted by the baseline: right frame
    assert np.all(np.linalg.norm(found - points_r[np.argsort(points_r[:, 0])], axis=1) < 0.002)
    assert all(f.std is None for f in loc.fruits)


def test_fruit_on_one_row_pair_by_assignment_and_occluded_fruit_stays_unmatched() -> None:
    same_row = np.array([[-0.05, 0.0, 0.35], [0.0, 0.0, 0.5], [0.05, 0.0, 0.42]])
    left, right = _pair(RIG, same_row)
    cv2.rectangle(right, (0, 0), (639, 479), (40, 120, 45), -1)
    right_only = _draw(CAM_R, np.eye(4), same_row[:2])
    loc = locate_fruit(left, right_only, rig=RIG)
    assert len(loc.fruits) == 2 and len(loc.unmatched_left) == 1
    order = np.argsort(loc.points_r[:, 0])
    assert np.all(np.linalg.norm(loc.points_r[order] - same_row[:2], axis=1) < 0.003)


def test_locate_fruit_needs_a_rig_or_the_simple_model() -> None:
    img = np.zeros((10, 10, 3), np.uint8)
    with pytest.raises(InvalidInputError, match="rig or the simple model"):
        locate_fruit(img, img)
