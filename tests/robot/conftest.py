"""Shared helpers of the robot tests: the slow 4x4 DH chain (dh_reference) and central finite
differences."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray

from dh_reference import slow_dh_forward


def central_jacobian(
    f: Callable[[NDArray[np.float64]], NDArray[np.float64]], x: NDArray[np.float64], h: float
) -> NDArray[np.float64]:
    """d f / d x by central differences: f maps (P,) to (N, 3); returns (N, 3, P)."""
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.fixture
def slow_dh() -> Callable[..., NDArray[np.float64]]:
    """The slow 4x4 DH chain, as a fixture (pytest runs with --import-mode=importlib)."""
    return slow_dh_forward


@pytest.fixture
def central_diff() -> Callable[..., NDArray[np.float64]]:
    """Central finite-difference Jacobians, as a fixture."""
    return central_jacobian
