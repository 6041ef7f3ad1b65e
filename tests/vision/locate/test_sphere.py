"""Sphere Hough finder (seed 001 BallFinder) on rendered depth maps with clutter and occlusion."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from calbench.errors import InvalidInputError
from calbench.vision.camera import CameraModel
from calbench.vision.locate import depth_to_points, find_sphere, find_sphere_in_depth

CAMERA = CameraModel(np.array([[500.0, 0, 160], [0, 500.0, 120], [0, 0, 1]]), np.zeros(5),
                     (320, 240))
RADIUS = 0.04
CENTRE = np.array([0.03, -0.02, 0.70])
SIGMA = 1e-3


def _rays():
    u, v = np.meshgrid(np.arange(320.0), np.arange(240.0))
    return np.stack([(u - 160) / 500.0, (v - 120) / 500.0, np.ones_like(u)], axis=-1)


def _sphere_depth(rays, centre, radius):
    """z-depth of the nearest intersection of each ray (z = 1 scaled) with a sphere, or inf."""
    a = np.sum(rays**2, axis=-1)
    b = -2 * rays @ centre
    c = centre @ centre - radius**2
    disc = b**2 - 4 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    return np.where(disc > 0, t, np.inf)


def _scene(rng, *, occlude=True):
    """Depth map: the fixture, a tilted background plane, a small blob near it, a second
    sphere far away, and a bar in front covering part of the fixture; depth noise SIGMA."""
    rays = _rays()
    depth = 0.80 / (1 - 0.3 * rays[..., 0])  # the plane z = 0.80 + 0.3 X, 6 cm behind
    for centre, radius in ((CENTRE, RADIUS), ([-0.075, 0.0, 0.69], 0.008),
                           ([-0.22, 0.08, 0.80], RADIUS)):
        depth = np.minimum(depth, _sphere_depth(rays, np.asarray(centre), radius))
    if occlude:
        depth[:, 170:178] = 0.45  # a bar in front, over part of the fixture
    depth += rng.normal(0, SIGMA, depth.shape)
    depth[rng.random(depth.shape) < 0.02] = 0.0  # dropouts: no disparity
    return depth


def test_finds_the_fixture_through_clutter_and_occlusion():
    rng = np.random.default_rng(0)
    seed = CENTRE + [0.012, -0.010, 0.015]  # the kinematic prediction is off by ~2 cm
    det = find_sphere_in_depth(_scene(rng), CAMERA, seed, RADIUS)
    assert det.found, det.reason
    err = det.centre - CENTRE
    assert np.all(np.abs(err) < 4 * det.std)
    assert np.linalg.norm(det.std) < 1e-4
    # the residual is the range noise along the rays: SIGMA in z-depth times |ray| (<= 1.01
    # here), a few % less for the inliers cut at 3 RMS (0.956-1.005 SIGMA over 8 seeds)
    assert det.rms == pytest.approx(SIGMA, rel=0.07)
    assert det.n_inliers > 500


def test_error_is_unbiased_and_the_predicted_std_is_the_spread_over_draws():
    rng = np.random.default_rng(1)
    n = 20
    z = []
    for _ in range(n):
        det = find_sphere_in_depth(_scene(rng, occlude=False), CAMERA, CENTRE + 0.01, RADIUS)
        z.append((det.centre - CENTRE) / det.std)
    # the mean of 20 unit-variance z-scores has std 0.22: a bias of 1 std (the distance
    # residual gave -1.2 in depth) fails
    assert np.all(np.abs(np.mean(z, axis=0)) < 3 / np.sqrt(n))
    # two-sided, per axis: if the std is right, the sum of 20 squared z-scores is chi2(20),
    # so at a family-wise 1 % over the 3 axes the RMS z-score lies in [0.56, 1.48]; a std
    # twice too large gives 0.5, half as large 2
    lo, hi = np.sqrt(chi2.ppf([0.01 / 6, 1 - 0.01 / 6], n) / n)
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    assert np.all((rms > lo) & (rms < hi)), (lo, hi, rms)


def test_free_radius_fit_recovers_the_radius():
    rng = np.random.default_rng(2)
    det = find_sphere_in_depth(_scene(rng), CAMERA, CENTRE, RADIUS * 1.1, fit_radius=True)
    assert det.found, det.reason
    assert det.radius_std is not None and det.radius_std < 1e-4
    assert abs(det.radius - RADIUS) < 4 * det.radius_std


def test_small_isolated_blob_is_rejected_by_the_contiguity_test():
    rng = np.random.default_rng(3)
    depth = np.full((240, 320), np.inf)
    depth = np.minimum(depth, _sphere_depth(_rays(), np.array([0.0, 0.0, 0.7]), 0.008))
    depth += rng.normal(0, SIGMA, depth.shape)
    depth[~np.isfinite(depth)] = 0.0
    det = find_sphere_in_depth(depth, CAMERA, [0.0, 0.0, 0.73], RADIUS)
    assert not det.found
    assert "large enough" in det.reason


def test_point_cloud_input_and_a_seed_far_from_everything():
    rng = np.random.default_rng(4)
    points = depth_to_points(_scene(rng), CAMERA)
    det = find_sphere(points, CENTRE + 0.01, RADIUS)
    assert det.found and np.linalg.norm(det.centre - CENTRE) < 4 * np.linalg.norm(det.std)
    far = find_sphere(points, [1.0, 1.0, 3.0], RADIUS)
    assert not far.found and "within" in far.reason
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        find_sphere(points[:, :2], CENTRE, RADIUS)
