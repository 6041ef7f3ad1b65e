"""Hand-eye runs from pose streams: pairing with a time offset, outlier reasons, the floor."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import compose, from_rotvec_t, invert, rotation_angle
from calbench.solve.handeye_run import pair_streams, run_hand_eye
from calbench.solve.pose_streams import interpolate_poses

X_TRUE = from_rotvec_t([0.1, -0.2, 1.2], [0.02, -0.05, 0.1])  # T_t_c
Z_TRUE = from_rotvec_t([0.0, 0.1, 0.3], [0.8, 0.1, 0.0])  # T_b_g


def _streams(rng: np.random.Generator, offset: float):
    """A smooth hand motion at 50 Hz and camera poses at 20 Hz on a clock `offset` s behind."""
    t_hand = np.arange(0.0, 30.0, 0.02)
    w = np.stack([np.sin(0.3 * t_hand), np.sin(0.21 * t_hand + 1), np.cos(0.17 * t_hand)], 1)
    hand = np.array([from_rotvec_t(0.6 * wi, 0.2 * wi[::-1]) for wi in w])
    t_cam = np.arange(0.5, 29.5, 0.05)
    at = interpolate_poses(t_cam + offset, t_hand, hand)
    cams = np.array([compose(invert(compose(H, X_TRUE)), Z_TRUE) for H in at])
    noise = [from_rotvec_t(rng.normal(0, 2e-3, 3), rng.normal(0, 5e-4, 3)) for _ in cams]
    return t_hand, hand, t_cam, np.array([c @ n for c, n in zip(cams, noise, strict=True)])


def test_streams_on_offset_clocks_give_the_offset_and_x_within_the_floor() -> None:
    rng = np.random.default_rng(0)
    t_hand, hand, t_cam, cams = _streams(rng, 0.04)
    pairs = pair_streams(t_hand, hand, t_cam, cams, spacing=0.25)
    assert pairs.offset_estimated and pairs.time_offset == pytest.approx(0.04, abs=0.004)
    assert np.all(np.diff(pairs.times) >= 0.25 - 1e-9)
    run = run_hand_eye(pairs)
    res = run.result
    # 4 floor units bound the error norm of X at about 4 sigma of its chi(3)-like spread
    assert rotation_angle(res.X[:3, :3] @ X_TRUE[:3, :3].T) < 4 * run.floor[0]
    assert np.linalg.norm(res.X[:3, 3] - X_TRUE[:3, 3]) < 4 * run.floor[1]
    assert run.floor_ratio == pytest.approx((1.0, 1.0), rel=0.05)
    fixed = pair_streams(t_hand, hand, t_cam, cams, spacing=0.25, time_offset=0.04)
    assert not fixed.offset_estimated and fixed.time_offset == 0.04


def test_an_outlier_pair_is_dropped_with_its_reason() -> None:
    rng = np.random.default_rng(1)
    t_hand, hand, t_cam, cams = _streams(rng, 0.0)
    pairs = pair_streams(t_hand, hand, t_cam, cams, spacing=0.5, time_offset=0.0)
    B = pairs.T_c_g.copy()
    B[7] = B[7] @ from_rotvec_t([0.2, 0.0, 0.0], [0.05, 0.0, 0.0])
    run = run_hand_eye(type(pairs)(pairs.T_b_t, B, pairs.camera_index, pairs.times, 0.0))
    assert run.result.outliers == (7,)
    (reason,) = run.outlier_reasons
    assert reason.startswith(f"camera pose {pairs.camera_index[7]} (t ")
    assert "from the consensus" in reason and "whitened residual" in reason


def test_eye_to_hand_defaults_to_ax_zb_and_unknown_methods_are_refused() -> None:
    rng = np.random.default_rng(2)
    hand = np.array([from_rotvec_t(rng.normal(0, 0.5, 3), rng.normal(0, 0.2, 3))
                     for _ in range(20)])
    T_b_c, T_t_g = X_TRUE, Z_TRUE
    cams = np.array([invert(T_b_c) @ H @ T_t_g for H in hand])
    pairs = pair_streams(None, hand, None, cams, setup="eye_to_hand")
    run = run_hand_eye(pairs, setup="eye_to_hand")
    assert run.result.method == "SHAH"
    np.testing.assert_allclose(run.result.X, T_b_c, atol=1e-6)
    with pytest.raises(InvalidInputError, match="unknown hand-eye method"):
        run_hand_eye(pairs, method="NOPE")
    with pytest.raises(InvalidInputError, match="one to one"):
        pair_streams(None, hand, None, cams[:5])
    with pytest.raises(InvalidInputError, match="one pose stream has times"):
        pair_streams(np.arange(20.0), hand, None, cams)


def test_streams_that_do_not_overlap_in_time_are_refused() -> None:
    t_hand, hand, t_cam, cams = _streams(np.random.default_rng(3), 0.0)
    with pytest.raises(DegenerateDataError, match="do not overlap"):
        pair_streams(t_hand, hand, t_cam, cams, time_offset=100.0)
