"""Zhang's closed form (seed 000 Eq. 3-9): homographies, K and the per-view poses recovered
exactly from noise-free views, against the camera that made them and against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import DegenerateDataError
from calbench.geometry.se3 import compose, from_rotvec_t, rotation_angle
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.intrinsics import (
    homography_dlt,
    initial_estimate,
    pose_from_homography,
    zhang_closed_form,
)
from calbench.vision.targets import Checkerboard

K = np.array([[1020.0, 0.0, 322.0], [0.0, 1015.0, 198.0], [0.0, 0.0, 1.0]])
CAMERA = CameraModel(K=K, dist=np.zeros(5), image_size=(640, 400))
BOARD = Checkerboard()


def _views(n: int = 6) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """n tilted views of the board at 2.5 m: object points, pixels, and the true T_c_g."""
    objs, imgs, poses = [], [], []
    for k in range(n):
        axis = np.array([np.cos(k * 1.1), np.sin(k * 1.1), 0.0])
        T = compose(from_rotvec_t([0, 0, 0], [0.05 * k - 0.1, 0.02 * k, 2.5]),
                    from_rotvec_t(axis * np.deg2rad(20 + 3 * k), [0, 0, 0]))
        obj = BOARD.object_points()
        p_c = obj @ T[:3, :3].T + T[:3, 3]
        objs.append(obj)
        imgs.append(project_points(CAMERA, p_c))
        poses.append(T)
    return objs, imgs, poses


def test_homography_maps_the_board_plane_onto_its_pixels() -> None:
    objs, imgs, _ = _views(1)
    H = homography_dlt(objs[0][:, :2], imgs[0])
    uvw = np.column_stack([objs[0][:, :2], np.ones(len(imgs[0]))]) @ H.T
    assert np.max(np.abs(uvw[:, :2] / uvw[:, 2:] - imgs[0])) < 1e-8
    H_cv, _ = cv2.findHomography(objs[0][:, :2], imgs[0])
    assert np.allclose(H, H_cv / H_cv[2, 2], rtol=1e-6, atol=1e-4)  # OpenCV stops earlier


def test_closed_form_and_poses_are_exact_without_noise() -> None:
    objs, imgs, poses = _views()
    Hs = [homography_dlt(o[:, :2], u) for o, u in zip(objs, imgs, strict=True)]
    K_est = zhang_closed_form(Hs)
    assert np.allclose(K_est, K, rtol=1e-6, atol=1e-4)
    for H, T in zip(Hs, poses, strict=True):
        R, t = pose_from_homography(K_est, H)
        assert float(rotation_angle(R @ T[:3, :3].T)) < 1e-7
        assert np.allclose(t, T[:3, 3], atol=1e-6)


def test_initial_estimate_returns_rodrigues_poses() -> None:
    objs, imgs, poses = _views()
    K_est, rvecs, tvecs = initial_estimate(objs, imgs, CAMERA.image_size)
    assert np.allclose(K_est, K, rtol=1e-6, atol=1e-3)
    R0 = cv2.Rodrigues(rvecs[0])[0]
    assert float(rotation_angle(R0 @ poses[0][:3, :3].T)) < 1e-6


def test_fronto_parallel_views_cannot_determine_the_focal_length() -> None:
    objs, imgs = [], []
    for k in range(3):
        T = from_rotvec_t([0, 0, 0.3 * k], [0.01 * k, 0.0, 2.0 + 0.1 * k])
        obj = BOARD.object_points()
        objs.append(obj)
        imgs.append(project_points(CAMERA, obj @ T[:3, :3].T + T[:3, 3]))
    Hs = [homography_dlt(o[:, :2], u) for o, u in zip(objs, imgs, strict=True)]
    with pytest.raises(DegenerateDataError, match="not positive definite"):
        zhang_closed_form(Hs)
