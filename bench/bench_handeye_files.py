"""`calbench calibrate hand-eye`'s pipeline on the real pose files, against OpenCV and the
sets' references (shared/data READMEs and reference_*results.json), in one run.

- ETH SR300 eye-in-hand (two unsynchronised streams): calbench pairs them (camera poses 0.5 s
  apart, time offset estimated), then PARK_NUMPY + the whitened robust refinement. OpenCV's
  cv2.calibrateHandEye (TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS) and
  cv2.calibrateRobotWorldHandEye (SHAH, LI) run on the same pairs (calibrate_hand_eye /
  calibrate_robot_world_hand_eye with refine=False call exactly those). Reference: the
  README's PARK at the best offset.
- CamOdoCal AR-tag eye-to-hand (42 pairs, pair 36 a gross outlier): calbench's AX = ZB (SHAH
  + robust refinement) against the same OpenCV closed forms on all 42 pairs. References: the
  published CamOdoCal solution and OpenCV PARK without pair 36.
Figures: the distance of X (or T_ee_tag) to each reference, and the scatter of the pose that
should be constant (T_base_target, T_base_camera) over the inlier pairs, with the ratio of
each method's scatter to calbench's.
Run: .venv/bin/python bench/bench_handeye_files.py
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from calbench.geometry.se3 import from_R_t, invert, rotation_angle
from calbench.io.pose_streams_format import read_pose_csv, read_transform_pairs
from calbench.solve.handeye import (
    HAND_EYE_METHODS,
    ROBOT_WORLD_METHODS,
    calibrate_hand_eye,
    calibrate_robot_world_hand_eye,
    pose_scatter,
)
from calbench.solve.handeye_run import pair_streams, run_hand_eye

SHARED_DATA = Path(os.environ.get("CALBENCH_SHARED_DATA",
                                  Path(__file__).resolve().parents[2] / "shared" / "data"))


def _distance(T, ref) -> str:
    d_rot = np.degrees(rotation_angle(T[:3, :3] @ ref[:3, :3].T))
    return f"{np.linalg.norm(T[:3, 3] - ref[:3, 3]) * 1e3:6.1f} mm {d_rot:5.2f} deg"


def _closed_forms(T_b_t, T_c_g, setup):
    out = {}
    for m in HAND_EYE_METHODS:
        out[f"cv2 {m}"] = calibrate_hand_eye(T_b_t, T_c_g, setup=setup, method=m, refine=False)
    for m in ROBOT_WORLD_METHODS:
        out[f"cv2 {m}"] = calibrate_robot_world_hand_eye(T_b_t, T_c_g, setup=setup, method=m,
                                                         refine=False)
    return out


def _table(title, ours, others, refs, pick, constant, inliers) -> None:
    print(f"\n{title}")
    base = pose_scatter(constant(ours)[inliers])
    head = "  ".join(f"to {name:24s}" for name in refs)
    print(f"  {'method':16s} {head}  scatter (inliers)           ratio to calbench")
    for name, res in [("calbench", ours), *others.items()]:
        dist = "  ".join(f"{_distance(pick(res), ref):27s}" for ref in refs.values())
        s = pose_scatter(constant(res)[inliers])
        print(f"  {name:16s} {dist}  {s[0] * 1e3:6.2f} mm {np.degrees(s[1]):5.2f} deg   "
              f"{s[0] / base[0]:5.2f} {s[1] / base[1]:5.2f}")


def eth() -> None:
    d = SHARED_DATA / "ethz-robot-arm-sr300-eye-in-hand"
    ref = json.loads((d / "reference_opencv_results.json").read_text())
    park = ref["opencv-python-headless 5.1.0.95"]["hand_eye"]["PARK_best_offset"]
    X_ref = from_R_t(Rotation.from_quat(park["quat_hand_cam_xyzw"]).as_matrix(),
                     park["t_hand_cam_m"])
    t0 = time.perf_counter()
    hand = read_pose_csv(d / "robot_arm_complete_bag_color_and_ir_base_link_sr300_hinge.csv")
    eye = read_pose_csv(d / "robot_arm_complete_bag_color_and_ir_target_ir.csv")
    pairs = pair_streams(hand.times, hand.poses, eye.times, invert(eye.poses))
    run = run_hand_eye(pairs)
    seconds = time.perf_counter() - t0
    inl = run.result.weights > 0
    _table(f"ETH SR300 eye-in-hand: {len(pairs.T_b_t)} pairs, offset "
           f"{pairs.time_offset * 1e3:+.1f} ms (README -18 ms), {len(run.result.outliers)} "
           f"dropped, {seconds:.2f} s from the files", run.result,
           _closed_forms(pairs.T_b_t, pairs.T_c_g, "eye_in_hand"), {"README PARK": X_ref},
           lambda r: r.X, lambda r: pairs.T_b_t @ r.X @ pairs.T_c_g, inl)
    print(f"  floor: {np.degrees(run.floor[0]):.3f} deg, {run.floor[1] * 1e3:.2f} mm; solver "
          f"{run.floor_ratio[0]:.2f}x; closed form {run.closed_form_distance[0]:.1f} / "
          f"{run.closed_form_distance[1]:.1f} floor units away")


def camodocal() -> None:
    d = SHARED_DATA / "camodocal-artag-eye-to-hand"
    ref = json.loads((d / "reference_opencv_results.json").read_text())
    ref = ref["opencv-python-headless 5.1.0.95"]
    pub = ref["reference_camodocal"]
    park36 = ref["opencv_hand_eye_without_pair36"]["PARK"]
    refs = {"CamOdoCal published": from_R_t(Rotation.from_quat(pub["quat_xyzw"]).as_matrix(),
                                            pub["t_ee_tag_m"]),
            "cv2 PARK without 36": from_R_t(Rotation.from_quat(park36["quat_xyzw"]).as_matrix(),
                                            park36["t_ee_tag_m"])}
    robot, camera = read_transform_pairs(d / "TransformPairsInput.yml")
    pairs = pair_streams(None, robot.poses, None, camera.poses, setup="eye_to_hand")
    run = run_hand_eye(pairs, setup="eye_to_hand")
    inl = run.result.weights > 0
    _table(f"CamOdoCal eye-to-hand: 42 pairs, calbench drops {list(run.result.outliers)}",
           run.result, _closed_forms(pairs.T_b_t, pairs.T_c_g, "eye_to_hand"), refs,
           lambda r: r.Z, lambda r: pairs.T_b_t @ r.Z @ invert(pairs.T_c_g), inl)
    print(f"  floor: {np.degrees(run.floor[0]):.3f} deg, {run.floor[1] * 1e3:.2f} mm; solver "
          f"{run.floor_ratio[0]:.2f}x; closed form {run.closed_form_distance[0]:.1f} / "
          f"{run.closed_form_distance[1]:.1f} floor units away")


if __name__ == "__main__":
    eth()
    camodocal()
