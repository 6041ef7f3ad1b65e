"""Repeatability of repeated measurements: the ISO 9283 figure by hand and against its
expectation for Gaussian scatter."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.solve.repeatability import repeatability


def test_iso9283_is_the_mean_distance_to_the_barycentre_plus_three_of_its_std_by_hand():
    # point 1 at -3, -1, 1, 3 mm along x (distances 3, 1, 1, 3 from its barycentre), point 2
    # at +-2 mm along y about its own (distances 2): pooled l = 2 mm, S_l = sqrt(4 / 7) mm
    mm = 1e-3
    p1 = np.array([0.5, 0.0, 0.2]) + np.array([[-3, 0, 0], [-1, 0, 0], [1, 0, 0], [3, 0, 0]]) * mm
    p2 = np.array([0.0, 0.4, 0.1]) + np.array([[0, 2, 0], [0, -2, 0], [0, 2, 0], [0, -2, 0]]) * mm
    rep = repeatability(np.stack([p1, p2], axis=1))
    assert rep.mean_mm == pytest.approx(2.0)
    assert rep.max_mm == pytest.approx(3.0)
    assert rep.iso9283_mm == pytest.approx(2.0 + 3 * np.sqrt(4 / 7))


def test_iso9283_of_gaussian_scatter_is_its_chi3_expectation():
    """K = 30 repetitions of N = 50 points with sigma = 0.1 mm per axis: a deviation from the
    repetitions' mean is Gaussian with sigma' = sigma sqrt((K - 1) / K) per axis, so its
    length is sigma' chi(3): E l = 1.5958 sigma', std 0.6734 sigma', l + 3 S_l -> 3.6160
    sigma'. From 1500 lengths l has a standard error of 0.017 sigma' and 3 S_l about 0.04:
    4 of their combined 0.045 sigma' is 5 % of the figure."""
    rng = np.random.default_rng(3)
    k, n, sigma = 30, 50, 1e-4
    points = rng.uniform(-0.3, 0.3, (n, 3)) + [0.0, 0.0, 1.0]
    rep = repeatability(points + rng.normal(0.0, sigma, (k, n, 3)))
    s = sigma * np.sqrt((k - 1) / k) * 1e3  # mm
    mean_chi3 = 2 * np.sqrt(2 / np.pi)
    expected = s * (mean_chi3 + 3 * np.sqrt(3 - mean_chi3**2))
    assert rep.mean_mm == pytest.approx(s * mean_chi3, rel=4 * 0.017 / 1.5958)
    assert rep.iso9283_mm == pytest.approx(expected, rel=0.05)
