"""Hand and camera pose streams: interpolation and the time offset between them.

A robot publishes hand (tool) poses T_b_t at its own rate and a camera detector publishes
target poses T_c_g at another, on clocks that differ by an unknown offset. Hand poses
are interpolated (linear in position, SLERP in rotation) at the camera times shifted by a
candidate offset; the offset at which the hand-eye closed form leaves the least position
scatter of A_i X B_i (constant for the true offset) is the estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation, Slerp

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import check_transform, from_R_t
from calbench.solve.handeye import Setup, _check_pairs, pose_scatter
from calbench.solve.handeye_closed_form import PARK_NUMPY, closed_form_axxb


def interpolate_poses(
    t_query: ArrayLike, t: ArrayLike, T: ArrayLike
) -> NDArray[np.float64]:
    """Poses (M, 4, 4) at times t_query (M,) s from a stream T (N, 4, 4) at increasing t (N,).

    Linear in position, SLERP in rotation. Raises InvalidInputError for a query outside the
    stream's time span.
    """
    tq, ts = np.asarray(t_query, dtype=float), np.asarray(t, dtype=float)
    T = check_transform(T, "T")
    if np.any(np.diff(ts) <= 0):
        raise InvalidInputError("pose stream times must be strictly increasing")
    if tq.min() < ts[0] or tq.max() > ts[-1]:
        raise InvalidInputError(
            f"query times [{tq.min():.3f}, {tq.max():.3f}] s leave the stream's span "
            f"[{ts[0]:.3f}, {ts[-1]:.3f}] s"
        )
    R = Slerp(ts, Rotation.from_matrix(T[:, :3, :3]))(tq).as_matrix()
    pos = np.column_stack([np.interp(tq, ts, T[:, i, 3]) for i in range(3)])
    return from_R_t(R, pos)


@dataclass(frozen=True, eq=False)
class TimeOffset:
    """offset: s to add to camera times to get hand times; scatter: metres at the offset;
    offsets, scatters: the coarse scan; used: indices of the camera samples used."""

    offset: float
    scatter: float
    offsets: NDArray[np.float64]
    scatters: NDArray[np.float64]
    used: NDArray[np.int64]


def estimate_time_offset(
    t_hand: ArrayLike,
    T_b_t: ArrayLike,
    t_cam: ArrayLike,
    T_c_g: ArrayLike,
    *,
    setup: Setup = "eye_in_hand",
    search: tuple[float, float] = (-0.2, 0.2),
    step: float = 0.01,
    method: str = PARK_NUMPY,
) -> TimeOffset:
    """Time offset between a hand pose stream and a camera pose stream.

    For each candidate offset the hand poses are interpolated at t_cam + offset, the closed
    form gives X, and the position scatter of A_i X B_i (should be constant) is the cost: a
    scan at `step` s over `search`, then a bounded 1-D minimisation around the best. Camera
    samples whose shifted times leave the hand stream for some offset are not used.
    """
    th, tc = np.asarray(t_hand, dtype=float), np.asarray(t_cam, dtype=float)
    keep = np.flatnonzero((tc + search[0] >= th[0]) & (tc + search[1] <= th[-1]))
    Bc = check_transform(T_c_g, "T_c_g")[keep]

    def pairs(offset: float):
        return _check_pairs(interpolate_poses(tc[keep] + offset, th, T_b_t), Bc, setup)[:2]

    def solve_X(offset: float):
        A, B = pairs(offset)
        return closed_form_axxb(A, B, method)

    def cost(offset: float, X) -> float:
        A, B = pairs(offset)
        return pose_scatter(A @ X @ B)[0]

    # X barely depends on the offset: scan with X fixed, re-solve X at the best, then refine
    offsets = np.arange(search[0], search[1] + step / 2, step)
    X_mid = solve_X(0.5 * (search[0] + search[1]))
    scatters = np.array([cost(o, X_mid) for o in offsets])
    best = float(offsets[np.argmin(scatters)])
    X_best = solve_X(best)
    fine = minimize_scalar(
        cost, bounds=(max(best - step, search[0]), min(best + step, search[1])),
        args=(X_best,), method="bounded", options={"xatol": 1e-4},
    )
    offset = float(fine.x)
    return TimeOffset(offset, cost(offset, solve_X(offset)), offsets, scatters, keep)
