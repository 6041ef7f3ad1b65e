"""Rectification and the parallel-axis depth model of seed 002 (Z = f L / d)."""

from __future__ import annotations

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
    assert rect.maps_l[0].shape == (480, 640)
    img = np.zeros((480, 640, 3), np.uint8)
    out_l, out_r = rect.remap(img, img)
    assert out_l.shape == img.shape and out_r.shape == img.shape
