"""Triangulation: exact on clean matches, covariance that predicts the scatter under noise."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.stereo import triangulate_points

CAM_L = CameraModel(
    K=np.array([[820.0, 0, 320], [0, 820.0, 240], [0, 0, 1]]),
    dist=np.array([-0.15, 0.05, 0.0, 0.0, 0.0]),
    image_size=(640, 480),
)
CAM_R = CameraModel(
    K=np.array([[830.0, 0, 330], [0, 828.0, 236], [0, 0, 1]]),
    dist=np.array([-0.12, 0.03, 0.0, 0.0, 0.0]),
    image_size=(640, 480),
)
T_R_L = from_rotvec_t([0.002, -0.02, 0.001], [-0.08, 0.0005, 0.001])


def _pixels(points_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return project_points(CAM_L, points_r, invert(T_R_L)), project_points(CAM_R, points_r)


@pytest.mark.parametrize("method", ["linear", "optimal"])
def test_clean_matches_triangulate_exactly(method: str) -> None:
    rng = np.random.default_rng(0)
    X = np.column_stack(
        [rng.uniform(-0.1, 0.1, 50), rng.uniform(-0.08, 0.08, 50), rng.uniform(0.3, 0.6, 50)]
    )
    u_l, u_r = _pixels(X)
    tri = triangulate_points(CAM_L, CAM_R, T_R_L, u_l, u_r, method=method)
    assert np.max(np.abs(tri.points_r - X)) < 1e-9
    assert np.all(tri.in_front) and np.max(tri.reprojection_px) < 1e-6


def test_predicted_covariance_matches_the_scatter_under_pixel_noise() -> None:
    rng = np.random.default_rng(1)
    X = np.array([[0.05, -0.03, 0.5]])
    u_l, u_r = _pixels(X)
    n, sigma = 2000, 0.5
    noisy_l = u_l + rng.normal(0.0, sigma, (n, 2))
    noisy_r = u_r + rng.normal(0.0, sigma, (n, 2))
    opt = triangulate_points(CAM_L, CAM_R, T_R_L, noisy_l, noisy_r, pixel_std=sigma)
    lin = triangulate_points(CAM_L, CAM_R, T_R_L, noisy_l, noisy_r, method="linear")
    predicted = opt.std[0]
    observed = np.std(opt.points_r, axis=0)
    # 2000 draws: the sample std is within about 3 % of the truth at 2 sigma
    assert np.all(np.abs(observed / predicted - 1.0) < 0.1)
    assert predicted[2] > 5 * predicted[0]  # depth is the weak direction of an 8 cm rig
    err_opt = np.mean(np.sum((opt.points_r - X) ** 2, axis=1))
    err_lin = np.mean(np.sum((lin.points_r - X) ** 2, axis=1))
    assert err_opt <= err_lin * 1.001


def test_unpaired_points_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="pair up"):
        triangulate_points(CAM_L, CAM_R, T_R_L, np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(InvalidInputError, match="method"):
        triangulate_points(CAM_L, CAM_R, T_R_L, np.zeros((1, 2)), np.zeros((1, 2)), method="x")
