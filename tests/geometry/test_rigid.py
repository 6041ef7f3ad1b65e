"""Rigid (Kabsch/Umeyama) and linear 12-parameter fits against seeded truth."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.rigid import fit_affine_linear, fit_rigid
from calbench.geometry.se3 import from_rotvec_t, rotation_angle, transform_points
from calbench.vision.targets import DotGrid

T_TRUE = from_rotvec_t([0.1, -0.2, 0.3], [0.4, -0.1, 0.8])
SIGMA = 0.5e-3


def _grid_with_heights(heights=(0.0,)):
    P = DotGrid().object_points()
    return np.vstack([P + [0.0, 0.0, h] for h in heights])


def _errors(T):
    return (float(rotation_angle(T[:3, :3] @ T_TRUE[:3, :3].T)),
            float(np.linalg.norm(T[:3, 3] - T_TRUE[:3, 3])))


def test_rigid_fit_is_at_the_floor_on_the_dot_grid():
    rng = np.random.default_rng(0)
    P = _grid_with_heights()
    errs, fits = [], []
    for _ in range(200):
        fit = fit_rigid(P, transform_points(T_TRUE, P) + rng.normal(0, SIGMA, P.shape))
        errs.append(_errors(fit.T_dst_src))
        fits.append(fit)
    rms = np.sqrt(np.mean(np.square(errs), axis=0))
    floor_rot = np.sqrt(np.mean([np.trace(f.cov[:3, :3]) for f in fits]))
    floor_t = np.sqrt(np.mean([np.trace(f.cov[3:, 3:]) for f in fits]))
    # ANCHORS: 14 mdeg for this grid and noise
    assert np.degrees(floor_rot) * 1e3 == pytest.approx(14.0, rel=0.1)
    assert rms[0] == pytest.approx(floor_rot, rel=0.15)
    assert rms[1] == pytest.approx(floor_t, rel=0.15)
    assert fits[-1].rms == pytest.approx(SIGMA * np.sqrt(3), rel=0.1)


def test_similarity_fit_recovers_scale_and_weights_silence_a_bad_point():
    rng = np.random.default_rng(1)
    P = _grid_with_heights()
    Q = 1.02 * transform_points(T_TRUE, P) + rng.normal(0, SIGMA, P.shape)
    fit = fit_rigid(P, Q, with_scale=True)
    # d residual / d scale = R (p - mean p): std(scale) = SIGMA / sqrt(sum |p - mean p|^2)
    std_scale = SIGMA / np.sqrt(np.sum((P - P.mean(axis=0)) ** 2))
    assert fit.scale == pytest.approx(1.02, abs=4 * std_scale)
    Q = transform_points(T_TRUE, P)
    Q[0] += 0.5
    w = np.ones(len(P))
    w[0] = 0.0
    fit = fit_rigid(P, Q, w)
    assert max(_errors(fit.T_dst_src)) < 1e-12
    assert fit.residuals[0] == pytest.approx(np.sqrt(3) * 0.5)


def test_reflection_is_never_returned():
    rng = np.random.default_rng(2)
    P = rng.normal(0, 0.1, (10, 3))
    mirrored = P * [1.0, 1.0, -1.0]
    fit = fit_rigid(P, mirrored)
    assert np.linalg.det(fit.T_dst_src[:3, :3]) == pytest.approx(1.0)


def test_rigid_fit_refuses_bad_input():
    P = _grid_with_heights()
    with pytest.raises(InvalidInputError, match="pair up"):
        fit_rigid(P, P[:-1])
    bad = P.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        fit_rigid(P, bad)
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        fit_rigid(P[:, :2], P[:, :2])
    line = np.outer(np.arange(5.0), [1.0, 2.0, 0.5])
    with pytest.raises(DegenerateDataError, match="collinear"):
        fit_rigid(line, line)
    with pytest.raises(DegenerateDataError, match="at least 3"):
        fit_rigid(P[:2], P[:2])


def test_linear_fit_on_planar_points_is_rank_deficient_and_points_to_the_rigid_fit():
    P = _grid_with_heights()
    with pytest.raises(DegenerateDataError, match=r"rank-deficient \(9 of 12\).*fit_rigid"):
        fit_affine_linear(P, transform_points(T_TRUE, P))


def test_linear_fit_with_height_spread_is_exact_without_noise_and_worse_than_rigid_with():
    P = _grid_with_heights((-0.1, 0.0, 0.1))
    exact = fit_affine_linear(P, transform_points(T_TRUE, P))
    assert exact.rank == 12
    assert exact.orthogonality_error < 1e-9 and exact.det == pytest.approx(1.0)
    rng = np.random.default_rng(3)
    rigid_err, linear_err, orthogonality = [], [], []
    for _ in range(100):
        Q = transform_points(T_TRUE, P) + rng.normal(0, SIGMA, P.shape)
        rigid_err.append(_errors(fit_rigid(P, Q).T_dst_src)[0])
        lin = fit_affine_linear(P, Q)
        U, _, Vt = np.linalg.svd(lin.T_dst_src[:3, :3])
        linear_err.append(rotation_angle(U @ Vt @ T_TRUE[:3, :3].T))
        orthogonality.append(lin.orthogonality_error)
    # ANCHORS: 1.39x the floor in rotation; 100 draws pin each RMS to ~4 %
    rms = np.sqrt(np.mean(np.square([linear_err, rigid_err, orthogonality]), axis=1))
    assert rms[0] > 1.15 * rms[1]
    # M = R + E with column j of E of variance v_j = sigma^2 (A^T A)^-1_jj per entry: to first
    # order |M^T M - I|_F^2 = |R^T E + E^T R|_F^2, whose expectation is 8 sum_j v_j
    A = np.column_stack([P, np.ones(len(P))])
    predicted = np.sqrt(8 * SIGMA**2 * np.trace(np.linalg.inv(A.T @ A)[:3, :3]))
    assert rms[2] == pytest.approx(predicted, rel=0.2)


def test_covariance_equals_the_inverse_of_the_stacked_per_point_jacobians():
    rng = np.random.default_rng(4)
    P = _grid_with_heights((0.0, 0.1))
    Q = 1.01 * transform_points(T_TRUE, P) + rng.normal(0, SIGMA, P.shape)
    w = rng.uniform(0.5, 2.0, len(P))
    fit = fit_rigid(P, Q, w, with_scale=True)
    R, t = fit.T_dst_src[:3, :3], fit.T_dst_src[:3, 3]
    x = fit.scale * P @ R.T
    # residual p_dst - exp([dphi]) x - t - dt: d/dphi = skew(x), d/dt = -I, per point
    J = np.zeros((3 * len(P), 6))
    J[:, 3:] = np.tile(-np.eye(3), (len(P), 1))
    J[0::3, 1], J[0::3, 2] = -x[:, 2], x[:, 1]
    J[1::3, 0], J[1::3, 2] = x[:, 2], -x[:, 0]
    J[2::3, 0], J[2::3, 1] = -x[:, 1], x[:, 0]
    W = np.repeat(w, 3)
    r = (Q - x - t).ravel()
    sigma2 = float(W @ r**2) / (3 * len(P) - 7)
    expected = sigma2 * np.linalg.inv(J.T @ (J * W[:, None]))
    np.testing.assert_allclose(fit.cov, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())
    assert fit.rms == pytest.approx(np.sqrt(float(w @ np.sum((Q - x - t) ** 2, axis=1)) / w.sum()))


def test_nan_is_refused_even_on_a_point_with_zero_weight():
    P = _grid_with_heights()
    Q = transform_points(T_TRUE, P)
    Q[5, 2] = np.inf
    w = np.ones(len(P))
    w[5] = 0.0
    with pytest.raises(InvalidInputError, match="points_dst contains NaN or inf"):
        fit_rigid(P, Q, w)
