"""A hand-eye calibration from recorded pose streams: pairing, solving, and its evidence.

What `calbench calibrate hand-eye` runs, on arrays (the files are io/pose_streams_format's):

1. pairing: paired streams (no times) are used as they are; timed streams are thinned to
   camera samples at least `spacing` s apart (consecutive poses of a continuous motion add
   little and their errors are correlated), the time offset between the clocks is estimated
   (solve/pose_streams.estimate_time_offset: the offset leaving the least scatter of A_i X B_i)
   unless given, and the robot poses are interpolated at the camera times plus the offset;
2. the solve (solve/handeye.py): eye-in-hand AX = XB by default (Park & Martin's closed form,
   then the whitened maximum-likelihood refinement), eye-to-hand AX = ZB by default (OpenCV's
   SHAH robot-world closed form, then the same refinement); robust: pairs beyond the
   chi-square(6) quantile that an inlier exceeds with probability 0.1 % / N are dropped, each
   with the reason (its whitened residual and its distance from the consensus);
3. the floor: the Cramer-Rao bound of X for these pose pairs at the solution and the
   estimated pose noise (solve.handeye.hand_eye_floor), as the expected error norm
   sqrt(tr C) for rotation (rad) and translation (m); the solver's predicted ratio is the
   same norm of its own covariance over the floor's (1.0: efficient), and the closed form's
   distance from the refined X is given in floor units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import rotation_angle
from calbench.solve.handeye import (
    HAND_EYE_METHODS,
    PARK_NUMPY,
    ROBOT_WORLD_METHODS,
    HandEyeResult,
    Setup,
    calibrate_hand_eye,
    calibrate_robot_world_hand_eye,
    hand_eye_floor,
)
from calbench.solve.pose_streams import estimate_time_offset, interpolate_poses

__all__ = ["DEFAULT_METHODS", "HandEyeRun", "PosePairs", "pair_streams", "run_hand_eye"]

DEFAULT_METHODS = {"eye_in_hand": PARK_NUMPY, "eye_to_hand": "SHAH"}


@dataclass(frozen=True, eq=False)
class PosePairs:
    """T_b_t (M, 4, 4) robot (hand) poses and T_c_g (M, 4, 4) target poses in the camera,
    paired; camera_index (M,) into the camera stream; times (M,) camera times s or None;
    time_offset s added to camera times to get robot times (None when untimed) and whether
    it was estimated."""

    T_b_t: NDArray[np.float64]
    T_c_g: NDArray[np.float64]
    camera_index: NDArray[np.int64]
    times: NDArray[np.float64] | None
    time_offset: float | None = None
    offset_estimated: bool = False


@dataclass(frozen=True, eq=False)
class HandEyeRun:
    """The result and its evidence (module docstring): floor (rotation rad, translation m)
    expected error norms of X at the Cramer-Rao bound; floor_ratio (rotation, translation):
    the solver's predicted error norm over the floor's; closed_form_distance (rotation,
    translation): the closed form's X from the refined one in floor units;
    outlier_reasons: one sentence per dropped pair, in result.outliers' order."""

    pairs: PosePairs
    result: HandEyeResult
    floor: tuple[float, float]
    floor_ratio: tuple[float, float]
    closed_form_distance: tuple[float, float]
    outlier_reasons: tuple[str, ...]


def _thin(times: NDArray[np.float64], spacing: float) -> NDArray[np.int64]:
    """Indices of samples at least `spacing` s after the previous one kept."""
    keep, last = [], -np.inf
    for i, t in enumerate(times):
        if t - last >= spacing:
            keep.append(i)
            last = t
    return np.array(keep, dtype=np.int64)


def pair_streams(
    robot_times: NDArray[np.float64] | None,
    T_b_t: NDArray[np.float64],
    camera_times: NDArray[np.float64] | None,
    T_c_g: NDArray[np.float64],
    *,
    setup: Setup = "eye_in_hand",
    spacing: float = 0.5,
    time_offset: float | None = None,
    search: tuple[float, float] = (-0.2, 0.2),
) -> PosePairs:
    """Pair a robot stream with a camera stream (module docstring, step 1). Both timed or
    both untimed (then of the same length)."""
    if (robot_times is None) != (camera_times is None):
        raise InvalidInputError("one pose stream has times and the other not: give two "
                                "timestamped CSV files or one transform-pairs file")
    if robot_times is None or camera_times is None:
        if len(T_b_t) != len(T_c_g):
            raise InvalidInputError(f"{len(T_b_t)} robot poses but {len(T_c_g)} camera poses: "
                                    "untimed streams must be paired one to one")
        return PosePairs(T_b_t, T_c_g, np.arange(len(T_c_g)), None)
    if not spacing >= 0:
        raise InvalidInputError(f"the pair spacing must be >= 0 s, got {spacing}")
    idx = _thin(camera_times, spacing)
    t_cam, B = camera_times[idx], T_c_g[idx]
    if time_offset is None:
        est = estimate_time_offset(robot_times, T_b_t, t_cam, B, setup=setup, search=search)
        idx, t_cam, B, offset = idx[est.used], t_cam[est.used], B[est.used], est.offset
    else:
        inside = (t_cam + time_offset >= robot_times[0]) & (t_cam + time_offset
                                                            <= robot_times[-1])
        idx, t_cam, B, offset = idx[inside], t_cam[inside], B[inside], float(time_offset)
    if len(idx) < 3:
        raise DegenerateDataError(
            f"only {len(idx)} camera poses fall within the robot stream's time span: the two "
            "files do not overlap in time (or --time-offset is wrong)")
    H = interpolate_poses(t_cam + offset, robot_times, T_b_t)
    return PosePairs(H, B, idx, t_cam, offset, time_offset is None)


def run_hand_eye(pairs: PosePairs, *, setup: Setup = "eye_in_hand", method: str | None = None,
                 robust: bool = True) -> HandEyeRun:
    """Solve the paired poses (module docstring, steps 2 and 3)."""
    method = DEFAULT_METHODS[setup] if method is None else method
    if method in ROBOT_WORLD_METHODS:
        res = calibrate_robot_world_hand_eye(pairs.T_b_t, pairs.T_c_g, setup=setup,
                                             method=method, robust=robust)
    elif method in HAND_EYE_METHODS or method == PARK_NUMPY:
        res = calibrate_hand_eye(pairs.T_b_t, pairs.T_c_g, setup=setup, method=method,
                                 robust=robust)
    else:
        known = ", ".join([PARK_NUMPY, *HAND_EYE_METHODS, *ROBOT_WORLD_METHODS])
        raise InvalidInputError(f"unknown hand-eye method {method!r}: use one of {known}")
    inl = np.flatnonzero(res.weights > 0)
    C = hand_eye_floor(pairs.T_b_t[inl], pairs.T_c_g[inl], res.X, res.Z, res.sigma, setup=setup)
    floor = (float(np.sqrt(np.trace(C[:3, :3]))), float(np.sqrt(np.trace(C[3:6, 3:6]))))
    own = (float(np.sqrt(np.trace(res.cov[:3, :3]))), float(np.sqrt(np.trace(res.cov[3:6, 3:6]))))
    d_rot = float(rotation_angle(res.X_closed_form[:3, :3] @ res.X[:3, :3].T))
    d_t = float(np.linalg.norm(res.X_closed_form[:3, 3] - res.X[:3, 3]))
    return HandEyeRun(pairs, res, floor, (own[0] / floor[0], own[1] / floor[1]),
                      (d_rot / floor[0], d_t / floor[1]), _outlier_reasons(res, pairs))


def _outlier_reasons(res: HandEyeResult, pairs: PosePairs) -> tuple[str, ...]:
    limit = float(np.sqrt(chi2.isf(1e-3 / len(res.weights), 6)))  # solve.handeye's test
    out = []
    for i in res.outliers:
        k = int(pairs.camera_index[i])
        which = f"pair {k}" if pairs.times is None else (
            f"camera pose {k} (t {pairs.times[i]:.3f} s)")
        out.append(
            f"{which}: whitened residual "
            f"{res.mahalanobis[i]:.1f} beyond {limit:.1f}, which an inlier exceeds with "
            f"probability 0.1 %/N; it lies {res.residual_trans[i] * 1e3:.0f} mm / "
            f"{np.degrees(res.residual_rot[i]):.1f} deg from the consensus")
    return tuple(out)
