"""Pose streams: interpolation, and the time offset of the ETHZ hand and camera streams."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.solve.handeye import calibrate_hand_eye, pose_scatter
from calbench.solve.pose_streams import estimate_time_offset, interpolate_poses
from shared_data import SHARED_DATA

ETHZ = SHARED_DATA / "ethz-robot-arm-sr300-eye-in-hand"


def read_pose_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,) s, T (N, 4, 4)) from rows t, x, y, z, qx, qy, qz, qw."""
    rows = np.loadtxt(path, delimiter=",")
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(rows[:, 4:8]).as_matrix()
    T[:, :3, 3] = rows[:, 1:4]
    return rows[:, 0], T


@pytest.fixture(scope="session")
def ethz_streams():
    if not ETHZ.exists():
        pytest.skip("ETHZ hand-eye data not present")
    hand = read_pose_csv(ETHZ / "robot_arm_complete_bag_color_and_ir_base_link_sr300_hinge.csv")
    eye = read_pose_csv(ETHZ / "robot_arm_complete_bag_color_and_ir_target_ir.csv")
    return hand, eye


def test_ethz_pose_streams_time_offset_and_hand_eye(ethz_streams):
    (t_hand, T_b_t), (t_eye, T_g_c) = ethz_streams
    ref = json.loads((ETHZ / "reference_opencv_results.json").read_text())
    ref = ref["opencv-python-headless 5.1.0.95"]
    park = ref["hand_eye"]["PARK_best_offset"]
    step = np.arange(0, len(t_eye), ref["step"])
    t_cam, T_c_g = t_eye[step], invert(T_g_c[step])
    offset = estimate_time_offset(t_hand, T_b_t, t_cam, T_c_g)
    assert offset.offset == pytest.approx(ref["best_time_offset_s"], abs=0.01)
    used = offset.used
    assert offset.scatter < park["pos_spread_rms_mm"] * 1e-3 * 1.05
    H = interpolate_poses(t_cam[used] + offset.offset, t_hand, T_b_t)
    res = calibrate_hand_eye(H, T_c_g[used])
    R_ref = Rotation.from_quat(park["quat_hand_cam_xyzw"]).as_matrix()
    assert np.degrees(rotation_angle(res.X[:3, :3] @ R_ref.T)) < 1.0
    assert np.linalg.norm(res.X[:3, 3] - park["t_hand_cam_m"]) < 0.005
    scatter_pos, _ = pose_scatter(H @ res.X @ T_c_g[used])
    # the refinement weighs pairs by their noise, not by this scatter: within 5 % of PARK's
    assert scatter_pos < park["pos_spread_rms_mm"] * 1e-3 * 1.05
    assert np.linalg.norm(res.Z[:3, 3] - park["target_in_base_m"]) < 0.005


def test_interpolation_refuses_times_outside_the_stream():
    T = from_rotvec_t([[0, 0, 0], [0, 0, 1.0]], [[0, 0, 0], [1.0, 0, 0]])
    mid = interpolate_poses([0.5], [0.0, 1.0], T)[0]
    assert rotation_angle(mid[:3, :3]) == pytest.approx(0.5)
    assert mid[0, 3] == pytest.approx(0.5)
    with pytest.raises(InvalidInputError, match="span"):
        interpolate_poses([1.5], [0.0, 1.0], T)
