"""Rectification and the parallel-axis depth model of seed 002 (Z = f L / d)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import DegenerateDataError
from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.stereo import (
    SEED_DEPTHS,
    fit_parallel_focal,
    parallel_model_deviation,
    parallel_points,
    rectify_points,
    rectify_stereo,
)

K = np.array([[822.0, 0, 320], [0, 822.0, 240], [0, 0, 1]])
IDEAL = CameraModel(K=K, dist=np.zeros(5), image_size=(640, 480))
T_PARALLEL = from_rotvec_t([0.0, 0.0, 0.0], [-0.08, 0.0, 0.0])
LENS_L = CameraModel(K=K, dist=np.array([-0.2, 0.05, 0, 0, 0]), image_size=(640, 480))
LENS_R = CameraModel(
    K=K * [[1.01], [1.01], [1]], dist=np.array([-0.18, 0.04, 0, 0, 0]), image_size=(640, 480)
)
T_REAL = from_rotvec_t([0.003, -0.02, 0.004], [-0.08, 0.001, 0.0015])


def _target_disparities(cam_l, cam_r, T_r_l) -> np.ndarray:
    """Seed 002 §3.2: a target on the left camera's axis at 300..600 mm; d = u_l - u_r."""
    P = np.column_stack([np.zeros_like(SEED_DEPTHS), np.zeros_like(SEED_DEPTHS), SEED_DEPTHS])
    return project_points(cam_l, P)[:, 0] - project_points(cam_r, P, T_r_l)[:, 0]


def _opencv_deviation(model, cam_l, cam_r, T_r_l) -> tuple[np.ndarray, np.ndarray]:
    """RMS 3D error (D,) of seed 002's Eq. 1-3 at SEED_DEPTHS, on the 9 x 7 grid of left rays
    (5 % margin) that the right camera sees, with OpenCV's undistortion and projections; and
    their squared errors."""
    w, h = cam_l.image_size
    us, vs = np.meshgrid(np.linspace(0.05 * w, 0.95 * w, 9), np.linspace(0.05 * h, 0.95 * h, 7))
    grid = np.column_stack([us.ravel(), vs.ravel()])[:, None]
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    rays = cv2.undistortPoints(grid, cam_l.K, cam_l.dist, None, None, None, criteria)
    rays = rays.reshape(-1, 2)
    rv, _ = cv2.Rodrigues(T_r_l[:3, :3])
    out = []
    for z in SEED_DEPTHS:
        P = np.column_stack([rays * z, np.full(len(rays), z)])
        ul = cv2.projectPoints(P, np.zeros(3), np.zeros(3), cam_l.K, cam_l.dist)[0].reshape(-1, 2)
        ur = cv2.projectPoints(P, rv, T_r_l[:3, 3], cam_r.K, cam_r.dist)[0].reshape(-1, 2)
        seen = np.all((ur >= 0) & (ur < [w, h]), axis=1)
        ul, ur, P = ul[seen], ur[seen], P[seen]
        Z = model.f_px * model.baseline / (ul[:, 0] - ur[:, 0])
        est = np.column_stack([(ul[:, 0] - model.cx) * Z / model.f_px,
                               (ul[:, 1] - model.cy) * Z / model.f_px, Z])
        out.append(np.sum((est - P) ** 2, axis=1))
    return np.array([np.sqrt(np.mean(e)) for e in out]), np.concatenate(out)


def test_focal_fit_is_exact_on_an_ideal_parallel_rig() -> None:
    d = _target_disparities(IDEAL, IDEAL, T_PARALLEL)
    model = fit_parallel_focal(SEED_DEPTHS, d, 0.08, principal_point=(320, 240))
    assert model.f_px == pytest.approx(822.0, abs=1e-9)
    assert model.f_seed_mean == pytest.approx(822.0, abs=1e-9)
    dev = parallel_model_deviation(model, IDEAL, IDEAL, T_PARALLEL)
    assert dev.max_m < 1e-9 and len(dev.per_depth_rms_m) == 31


def test_deviation_from_the_full_model_grows_with_toe_in_and_distortion() -> None:
    d = _target_disparities(LENS_L, LENS_R, T_REAL)
    model = fit_parallel_focal(SEED_DEPTHS, d, 0.08, principal_point=(320, 240))
    dev = parallel_model_deviation(model, LENS_L, LENS_R, T_REAL)
    # a 1.1 degree toe-in and -0.2 k1 put the simple model centimetres off at the edges
    assert dev.max_m > 0.01 and dev.rms_m > 0.003
    assert dev.per_depth_rms_m[-1] > dev.per_depth_rms_m[0]
    # ... by exactly as much as OpenCV's projections and seed 002 Eq. 1-3 by hand give
    per_depth, sq = _opencv_deviation(model, LENS_L, LENS_R, T_REAL)
    np.testing.assert_allclose(dev.per_depth_rms_m, per_depth, rtol=1e-6)
    assert dev.rms_m == pytest.approx(np.sqrt(np.mean(sq)), rel=1e-6)
    assert dev.max_m == pytest.approx(np.sqrt(np.max(sq)), rel=1e-6)
    # ... while on the axis where f was fitted it is within a few millimetres
    P = np.array([[0.0, 0.0, 0.45]])
    est = parallel_points(model, project_points(LENS_L, P), project_points(LENS_R, P, T_REAL))
    assert np.linalg.norm(est - P) < 0.005


def test_focal_fit_refuses_non_positive_disparities() -> None:
    with pytest.raises(DegenerateDataError, match="positive"):
        fit_parallel_focal([0.3, 0.4], [10.0, -1.0], 0.08)


def test_rectified_matches_share_a_row() -> None:
    rng = np.random.default_rng(0)
    X = np.column_stack(
        [rng.uniform(-0.1, 0.1, 40), rng.uniform(-0.08, 0.08, 40), rng.uniform(0.4, 0.8, 40)]
    )
    u_l = project_points(LENS_L, X, invert(T_REAL))
    u_r = project_points(LENS_R, X)
    rect = rectify_stereo(LENS_L, LENS_R, T_REAL)
    r_l = rectify_points(rect, LENS_L, u_l, "left")
    r_r = rectify_points(rect, LENS_R, u_r, "right")
    assert np.max(np.abs(r_l[:, 1] - r_r[:, 1])) < 1e-6
    assert np.all(r_l[:, 0] - r_r[:, 0] > 0)
    # the disparity is the depth's: through Q, (x, y, d) is the point in the rectified left
    # frame R_l X_l (the depth maps rely on it)
    h = np.column_stack([r_l, r_l[:, 0] - r_r[:, 0], np.ones(len(r_l))]) @ rect.Q.T
    X_l = X @ invert(T_REAL)[:3, :3].T + invert(T_REAL)[:3, 3]
    np.testing.assert_allclose(h[:, :3] / h[:, 3:], X_l @ rect.R_l.T, atol=1e-6)
    assert rect.maps_l[0].shape == (480, 640)
    img = np.zeros((480, 640, 3), np.uint8)
    out_l, out_r = rect.remap(img, img)
    assert out_l.shape == img.shape and out_r.shape == img.shape
