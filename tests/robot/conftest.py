"""Shared helpers of the robot tests: a slow 4x4 DH chain and central finite differences."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray


def _rz(t: float) -> NDArray[np.float64]:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t: float) -> NDArray[np.float64]:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def _tz(d: float) -> NDArray[np.float64]:
    m = np.eye(4)
    m[2, 3] = d
    return m


def _tx(a: float) -> NDArray[np.float64]:
    m = np.eye(4)
    m[0, 3] = a
    return m


def slow_dh_forward(rows, convention: str, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """T_b_n (N, 4, 4) by plain 4x4 products; rows: (theta_offset, d, a, alpha) per joint."""
    out = []
    for qrow in np.atleast_2d(q):
        t = np.eye(4)
        for (theta0, d, a, alpha), qi in zip(rows, qrow, strict=True):
            th = qi + theta0
            if convention == "standard":
                t = t @ _rz(th) @ _tz(d) @ _tx(a) @ _rx(alpha)
            else:
                t = t @ _tx(a) @ _rx(alpha) @ _rz(th) @ _tz(d)
        out.append(t)
    return np.array(out)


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
