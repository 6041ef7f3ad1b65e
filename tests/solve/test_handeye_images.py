"""Image-based eye-in-hand calibration on the ROS-Industrial circle-grid photos: calbench's dot
grid detector, intrinsics and hand-eye solver, against the data set's hand-eye reference."""

from __future__ import annotations

import json

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from calbench.geometry.se3 import from_R_t, rotation_angle
from calbench.solve.handeye import calibrate_hand_eye, pose_scatter
from calbench.vision.detect import detect_dotgrid
from calbench.vision.intrinsics import calibrate_intrinsics
from calbench.vision.targets import DotGrid

FOLDER = "rosi-circlegrid-10x10-eye-in-hand"
BOARD = DotGrid(10, 10, 0.025)  # the spacing the robot data agrees with (data README)


def _wrist_pose(path) -> np.ndarray:
    """T_base_wrist (4, 4) of a pose file: x, y, z metres and a unit quaternion."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    v = {k: fs.getNode(k).real() for k in ("x", "y", "z", "qx", "qy", "qz", "qw")}
    fs.release()
    R = Rotation.from_quat([v["qx"], v["qy"], v["qz"], v["qw"]]).as_matrix()
    return from_R_t(R, [v["x"], v["y"], v["z"]])


def test_rosi_photos_give_the_reference_hand_eye_and_a_steady_target(shared_data) -> None:
    folder = shared_data / FOLDER
    ref = json.loads((folder / "reference_opencv_results.json").read_text())
    park = ref["spacing_0.025"]["opencv-python-headless 5.1.0.95"]["hand_eye_cam2gripper"]["PARK"]
    objs, dots, wrist = [], [], []
    for i in range(15):
        det = detect_dotgrid(cv2.imread(str(folder / "images" / f"{i}.png")), BOARD,
                             origin_mark=True)  # the same board frame in every view
        assert det.found, (i, det.reason)
        objs.append(BOARD.object_points()[det.indices])
        dots.append(det.points)
        wrist.append(_wrist_pose(folder / "poses" / f"{i}.yaml"))
    cam = calibrate_intrinsics(objs, dots, (640, 480))
    assert cam.rejected == ()
    H = np.array(wrist)[list(cam.used)]
    res = calibrate_hand_eye(H, np.array(cam.T_c_g))
    assert res.frames == ("T_hand_cam", "T_base_target") and res.outliers == ()
    # the data README's tolerances: rotation within 1.5 deg of PARK's, translation within 15 mm
    R_park = Rotation.from_quat(park["quat_xyzw"]).as_matrix()
    assert np.degrees(rotation_angle(res.X[:3, :3] @ R_park.T)) < 1.5
    assert np.linalg.norm(res.X[:3, 3] - park["t_wrist_camera_m"]) < 0.015
    # (0.72 deg and 10.5 mm here: calbench's dots and intrinsics, not OpenCV's). The target
    # stays put in the base: 2.96 mm RMS scatter against PARK's 4.79 mm on OpenCV's detections
    scatter, _ = pose_scatter(H @ res.X @ np.array(cam.T_c_g))
    assert scatter < park["target_in_base_pos_spread_rms_mm"] * 1e-3
