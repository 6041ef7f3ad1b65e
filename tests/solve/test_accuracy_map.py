"""The accuracy map: its values are transform_points_with_std's (with the cameras' terms as
cov_w and the arm's term), points out of view or reach are masked, and T_w_r's covariance from
the camera-to-world fit matches finite differences of T_w_g T_r_g^-1."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, from_R_t, from_rotvec_t, invert, transform_points
from calbench.geometry.so3 import exp, log
from calbench.hardware.sim import build_modules
from calbench.solve.accuracy_map import (
    CalibrationUnderTest,
    camera_to_world_cov,
    positioning_accuracy,
    positioning_accuracy_map,
    seen_by_both,
)
from calbench.solve.design import uniform_configurations
from calbench.solve.kinematic import calibrate
from calbench.solve.kinematic_model import synthetic_dataset
from calbench.solve.uncertainty import (
    arm_uncertainty,
    rig_point_covariance_w,
    transform_jacobian,
    transform_points_with_std,
)
from calbench.vision.camera import project_points

HEIGHTS_W = (-0.1, 0.0, 0.1)  # the plate at 700, 800 and 900 mm, h_ref 800 mm


def _spd(rng: np.random.Generator, scale: float) -> np.ndarray:
    A = rng.normal(size=(6, 6)) * scale
    return A @ A.T + np.eye(6) * scale**2


@pytest.fixture(scope="module")
def calibration() -> CalibrationUnderTest:
    """The simulated kiwifruit module as the workflow sees it: its rig and cameras-to-world,
    the arm calibrated from 40 dots at 0.5 mm in its base frame, and covariances of the order
    a calibration gives (0.1-0.3 mrad, 0.1-0.3 mm)."""
    spec = build_modules("kiwifruit", 0)["m1"].spec
    rng = np.random.default_rng(4)
    q = uniform_configurations(spec.nominal, 40, rng)
    T_w_b = invert(spec.T_b_w)
    ds = synthetic_dataset(spec.true_geometry, spec.nominal, q, T_m_b=T_w_b, sigma=5e-4,
                           rng=rng, prior=T_w_b)
    result = calibrate(ds, "full")
    return CalibrationUnderTest(
        spec.rig.left, spec.rig.right, spec.rig.T_r_l, _spd(rng, 1e-4), spec.T_w_r0,
        _spd(rng, 1e-4), invert(result.T_m_b), _spd(rng, 1e-4), arm_uncertainty(result, ds))


def test_the_map_is_transform_points_with_std_with_the_cameras_terms(calibration) -> None:
    cal = calibration
    m = positioning_accuracy_map(cal, HEIGHTS_W, n=15)
    a = m.accuracy
    assert m.std.shape == (3, len(m.y_w), len(m.x_w)) and len(m.x_w) == 15
    grid = a.points_w.reshape(*m.std.shape, 3)  # std[h, j, i] is at (x_i, y_j, height_h)
    np.testing.assert_array_equal(grid[2, 1, 4], [m.x_w[4], m.y_w[1], HEIGHTS_W[2]])
    p_w = a.points_w
    p_r = transform_points(invert(cal.T_w_r), p_w)
    J = transform_jacobian(cal.T_w_r, p_r)
    cov_w = (rig_point_covariance_w(cal.camera_l, cal.camera_r, cal.T_r_l, cal.cov_rig,
                                    cal.T_w_r, p_w) + J @ cal.cov_w_r @ J.transpose(0, 2, 1))
    fruit = transform_points_with_std(p_w, cal.T_b_w, cal.cov_b_w, cov_w=cov_w, arm=cal.arm)
    commanded = transform_points_with_std(p_w, cal.T_b_w, cal.cov_b_w, arm=cal.arm)
    alone = transform_points_with_std(p_w, cal.T_b_w, cal.cov_b_w)
    ok = a.seen & a.reachable
    assert 0.2 < ok.mean() < 0.9
    np.testing.assert_array_equal(a.reachable, fruit.reachable)
    np.testing.assert_allclose(a.std[ok], np.sqrt(np.sum(fruit.std_b[ok] ** 2, axis=1)),
                               rtol=1e-12)
    np.testing.assert_allclose(a.std_commanded[ok],
                               np.sqrt(np.sum(commanded.std_b[ok] ** 2, axis=1)), rtol=1e-12)
    assert np.all(np.isnan(a.std[~ok])) and np.all(np.isnan(a.std_commanded[~ok]))
    # the arm's and the cameras' terms are both in: each adds variance everywhere
    assert np.all(a.std_commanded[ok] ** 2 > 1.01 * np.sum(alone.std_b[ok] ** 2, axis=1))
    assert np.all(a.std[ok] > a.std_commanded[ok])


def test_a_point_out_of_view_or_reach_is_masked(calibration) -> None:
    cal = calibration
    centre = cal.T_w_r[:3, 3] + [0.0, 0.0, 0.65]  # above the rig, on the plate
    points = np.array([centre, centre + [3.0, 0.0, 0.0], centre - [0.0, 0.0, 1.0],
                       centre + [0.0, 0.0, 1.5]])
    a = positioning_accuracy(cal, points)
    # beside the view; behind the cameras; seen but 1.5 m above the plate, beyond the arm
    np.testing.assert_array_equal(a.seen, [True, False, False, True])
    np.testing.assert_array_equal(a.reachable[[0, 3]], [True, False])
    assert np.isfinite(a.std[0]) and np.all(np.isnan(a.std[1:]))
    # seen means inside both images: the map's border points project inside, just beyond out
    m = positioning_accuracy_map(cal, [0.0], n=41)
    seen = m.accuracy.seen
    for camera, T_c_w in ((cal.camera_r, invert(cal.T_w_r)),
                          (cal.camera_l, compose(invert(cal.T_r_l), invert(cal.T_w_r)))):
        uv = project_points(camera, transform_points(T_c_w, m.accuracy.points_w[seen]))
        assert np.all((uv >= 0) & (uv < camera.image_size))
    assert 0.2 < seen.mean() < 0.95
    assert np.array_equal(seen_by_both(cal, m.accuracy.points_w), seen)


def test_a_point_the_lens_model_folds_into_the_image_is_masked(calibration) -> None:
    """The kiwifruit lens (k1 -0.22, k2 0.11, k3 -0.02) maps a ray 66 degrees off the axis
    (x/z = 2.3, far beyond its 640x400 view's ~1.1) back into the image; a rig of two such
    cameras 1 mm apart sees it inside both images, and only the fold check masks it."""
    cal = replace(calibration, camera_l=calibration.camera_r,
                  T_r_l=from_rotvec_t(np.zeros(3), [-0.001, 0.0, 0.0]))
    p_r = np.array([[2.3 * 0.65, 0.0, 0.65], [0.1, 0.05, 0.65]])
    for camera, T_c_r in ((cal.camera_r, np.eye(4)), (cal.camera_l, invert(cal.T_r_l))):
        uv = project_points(camera, transform_points(T_c_r, p_r))
        assert np.all((uv >= 0) & (uv < camera.image_size))
    np.testing.assert_array_equal(seen_by_both(cal, transform_points(cal.T_w_r, p_r)),
                                  [False, True])


def test_camera_to_world_covariance_matches_finite_differences() -> None:
    rng = np.random.default_rng(2)
    T_w_g = from_rotvec_t(rng.normal(size=3) * 0.2, rng.normal(size=3))
    T_r_g = from_rotvec_t(rng.normal(size=3) * 0.2, rng.normal(size=3))
    T_w_r = compose(T_w_g, invert(T_r_g))
    h = 1e-6
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        # RigidFit's perturbation of T_r_g: (exp([phi]) R, t + tau); T_w_r's read back alike
        moved = compose(T_w_g, invert(from_R_t(exp(d[:3]) @ T_r_g[:3, :3], T_r_g[:3, 3] + d[3:])))
        step = np.concatenate([log(moved[:3, :3] @ T_w_r[:3, :3].T), moved[:3, 3] - T_w_r[:3, 3]])
        C = camera_to_world_cov(T_w_g, T_r_g, np.outer(d, d))
        np.testing.assert_allclose(C, np.outer(step, step), atol=1e-16)


def test_bad_input_is_refused_with_the_reason(calibration) -> None:
    with pytest.raises(InvalidInputError, match="heights_w"):
        positioning_accuracy_map(calibration, [])
    with pytest.raises(InvalidInputError, match="at least 2"):
        positioning_accuracy_map(calibration, [0.0], n=1)
    with pytest.raises(InvalidInputError, match="do not look at"):
        positioning_accuracy_map(calibration, [-5.0])  # below the upward-looking cameras
    with pytest.raises(InvalidInputError, match="cov_w_r"):
        CalibrationUnderTest(calibration.camera_l, calibration.camera_r, calibration.T_r_l,
                             calibration.cov_rig, calibration.T_w_r, np.zeros((3, 3)),
                             calibration.T_b_w, calibration.cov_b_w, calibration.arm)
