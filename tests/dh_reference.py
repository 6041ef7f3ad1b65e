"""An independent forward model for the tests: a DH chain by plain 4x4 products, one
configuration and one joint at a time (none of calbench.robot's vectorised code)."""

from __future__ import annotations

import numpy as np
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


def slow_tool_points(chain, q: NDArray[np.float64], T_m_b: NDArray[np.float64]):
    """The tool points (N, 3) of a calbench DHChain at joints q (N, n), in the measurement
    frame T_m_b @ T_b_n @ [tool, 1], by slow_dh_forward."""
    rows = [(j.theta_offset, j.d, j.a, j.alpha) for j in chain.joints]
    T = T_m_b @ slow_dh_forward(rows, chain.convention, q)
    return T[:, :3, :3] @ np.asarray(chain.tool) + T[:, :3, 3]
