"""calbench/stereo@1: round trip, refusal of other documents, the OpenCV YAML export."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.io.stereo_format import (
    export_stereo_opencv_yaml,
    read_stereo,
    stereo_from_dict,
    stereo_to_dict,
    write_stereo,
)
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.stereo import StereoRig, calibrate_stereo, ideal_pixels
from calbench.vision.targets import DotGrid

CAM_L = CameraModel(
    np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]]),
    np.array([-0.1, 0.02, 0.001, 0.0, 0.0]),
    (640, 480),
)
CAM_R = CameraModel(
    np.array([[805.0, 0, 325], [0, 803.0, 238], [0, 0, 1]]),
    np.array([-0.09, 0.01, 0.0, 0.001, 0.0]),
    (640, 480),
)
T_R_L = from_rotvec_t([0.003, -0.02, 0.001], [-0.08, 0.001, 0.0005])


def _points() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    X = np.column_stack(
        [rng.uniform(-0.1, 0.1, 30), rng.uniform(-0.1, 0.1, 30), rng.uniform(0.5, 0.9, 30)]
    )
    return project_points(CAM_L, X, invert(T_R_L)), project_points(CAM_R, X)


def test_round_trip_keeps_the_rig_and_writes_the_seed_epipolar_constraint(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    board = DotGrid(cols=7, rows=5, pitch=0.05)
    views, L, R = [], [], []
    for _ in range(4):
        T = from_rotvec_t(rng.normal(0, 0.2, 3), [rng.normal(0, 0.03), 0.0, 0.8])
        views.append(board.object_points())
        L.append(
            project_points(CAM_L, board.object_points(), invert(T_R_L) @ T)
            + rng.normal(0, 0.1, (35, 2))
        )
        R.append(project_points(CAM_R, board.object_points(), T) + rng.normal(0, 0.1, (35, 2)))
    res = calibrate_stereo(views, L, R, CAM_L, CAM_R)
    path = tmp_path / "stereo.json"
    write_stereo(path, stereo_to_dict(res))
    doc = json.loads(path.read_text())
    assert doc["format"] == "calbench/stereo@1" and doc["left"]["format"] == "calbench/camera@1"
    assert set(doc["std"]) == {"t", "rotvec", "baseline", "rotation"}
    # the full covariance of T_r_l, for the accuracy map's rig term; its diagonal is std's
    np.testing.assert_array_equal(doc["cov_rig"], res.cov_rig)
    np.testing.assert_allclose(np.sqrt(np.diag(doc["cov_rig"])[3:]), doc["std"]["t"], rtol=1e-9)
    rig = read_stereo(path)
    assert np.allclose(rig.T_r_l, res.T_r_l, atol=1e-15)
    assert np.allclose(rig.camera_l.K, res.camera_l.K) and np.allclose(
        rig.camera_r.dist, res.camera_r.dist
    )
    assert rig.rms_px == pytest.approx(res.rms_px)
    u_l, u_r = _points()
    F = np.array(doc["F"])
    q_l = np.column_stack([ideal_pixels(CAM_L, u_l), np.ones(30)])
    q_r = np.column_stack([ideal_pixels(CAM_R, u_r), np.ones(30)])
    alg = np.abs(np.sum(q_l * (q_r @ F.T), axis=1)) / np.linalg.norm(q_r @ F.T, axis=1)
    assert np.max(alg) < 0.05  # pixels, at the calibrated (not the true) rig


def test_other_documents_are_refused_with_the_reason(tmp_path: Path) -> None:
    good = stereo_to_dict(StereoRig(CAM_L, CAM_R, T_R_L))
    with pytest.raises(InvalidInputError, match="unsupported stereo format version 'calbench/st"):
        stereo_from_dict({**good, "format": "calbench/stereo@2"})
    with pytest.raises(InvalidInputError, match="no 'right' camera"):
        stereo_from_dict({k: v for k, v in good.items() if k != "right"})
    bad = np.array(good["T_r_l"])
    bad[0, 0] = 2.0
    with pytest.raises(InvalidInputError, match="T_r_l is not a rigid transform: its rotation"):
        stereo_from_dict({**good, "T_r_l": bad.tolist()})
    with pytest.raises(InvalidInputError, match="left camera"):
        stereo_from_dict({**good, "left": {"format": "calbench/camera@9"}})
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(InvalidInputError, match="x.json is not valid JSON"):
        read_stereo(tmp_path / "x.json")
    with pytest.raises(InvalidInputError, match="cannot read stereo file"):
        read_stereo(tmp_path / "missing.json")


def test_opencv_yaml_export_uses_opencv_conventions(tmp_path: Path) -> None:
    path = tmp_path / "stereo.yaml"
    export_stereo_opencv_yaml(path, StereoRig(CAM_L, CAM_R, T_R_L, rms_px=0.2))
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    R, T, F = fs.getNode("R").mat(), fs.getNode("T").mat(), fs.getNode("F").mat()
    assert np.allclose(R, T_R_L[:3, :3]) and np.allclose(T.ravel(), T_R_L[:3, 3])
    assert np.allclose(fs.getNode("M1").mat(), CAM_L.K) and fs.getNode("rms").real() == 0.2
    u_l, u_r = _points()
    q_l = np.column_stack([ideal_pixels(CAM_L, u_l), np.ones(30)])
    q_r = np.column_stack([ideal_pixels(CAM_R, u_r), np.ones(30)])
    # OpenCV's convention: x_r^T F x_l = 0
    lines = q_l @ F.T
    assert np.max(np.abs(np.sum(q_r * lines, axis=1)) / np.linalg.norm(lines[:, :2], axis=1)) < 1e-6
