"""calbench/camera@1 round trips, evidence from a calibration, and the OpenCV / ROS exports."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t
from calbench.io.camera_format import (
    CAMERA_FORMAT,
    camera_from_dict,
    camera_to_dict,
    export_camera,
    read_camera,
    ros_camera_info_yaml,
    write_camera,
)
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.intrinsics import calibrate_intrinsics
from calbench.vision.targets import Checkerboard

CAMERA = CameraModel(
    np.array([[1400.0, 0, 960.0], [0, 1401.0, 600.0], [0, 0, 1]]),
    [-0.25, 0.1, 0.001, -0.0005, 0.0],
    (1920, 1200),
)


def calibrated():
    rng = np.random.default_rng(0)
    obj = Checkerboard().object_points()
    poses = [
        from_rotvec_t([0.4 * np.cos(a), 0.4 * np.sin(a), 0.1], [0.0, 0.0, 1.8])
        for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)
    ]
    imgs = [project_points(CAMERA, obj, T) + rng.normal(0, 0.2, (54, 2)) for T in poses]
    imgs[3] = imgs[3] + np.where(np.arange(54)[:, None] == 7, 9.0, 0.0)
    return calibrate_intrinsics([obj] * 8, imgs, CAMERA.image_size)


def test_bare_camera_round_trips_exactly() -> None:
    doc = camera_to_dict(CAMERA)
    assert doc["format"] == CAMERA_FORMAT and doc["image_size"] == [1920, 1200]
    assert set(doc) == {"format", "image_size", "K", "dist"}
    back = camera_from_dict(json.loads(json.dumps(doc)))
    np.testing.assert_array_equal(back.K, CAMERA.K)
    np.testing.assert_array_equal(back.dist, CAMERA.dist)
    assert back.image_size == CAMERA.image_size


def test_document_with_result_carries_the_evidence(tmp_path: Path) -> None:
    result = calibrated()
    names = [f"img_{i:02d}.png" for i in range(8)]
    doc = camera_to_dict(
        result.camera,
        result=result,
        view_names=names,
        rejected_before=[("img_99.png", "board not found")],
    )
    assert doc["views_used"] == 7 and doc["rms_px"] == pytest.approx(result.rms_px)
    assert doc["views_rejected"][0] == {"image": "img_99.png", "reason": "board not found"}
    assert doc["views_rejected"][1]["image"] == "img_03.png"
    assert set(doc["std"]) == {"fx", "fy", "cx", "cy", "dist"} and len(doc["std"]["dist"]) == 5
    path = tmp_path / "camera.json"
    write_camera(path, doc)
    back = read_camera(path)
    np.testing.assert_array_equal(back.K, result.camera.K)


def test_unknown_format_or_version_is_refused_by_name(tmp_path: Path) -> None:
    doc = camera_to_dict(CAMERA)
    with pytest.raises(InvalidInputError, match="calbench/camera@2"):
        camera_from_dict({**doc, "format": "calbench/camera@2"})
    with pytest.raises(InvalidInputError, match="'K' must have shape"):
        camera_from_dict({**doc, "K": [[1, 0], [0, 1]]})
    with pytest.raises(InvalidInputError, match="no 'dist'"):
        camera_from_dict({k: v for k, v in doc.items() if k != "dist"})
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InvalidInputError, match="bad.json is not valid JSON"):
        read_camera(bad)
    assert camera_from_dict({**doc, "extra": 1}).fx == CAMERA.fx


def test_opencv_yaml_export_reads_back_with_file_storage(tmp_path: Path) -> None:
    path = tmp_path / "camera.yaml"
    export_camera(path, CAMERA, "opencv-yaml", rms_px=0.21)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    np.testing.assert_array_equal(fs.getNode("camera_matrix").mat(), CAMERA.K)
    np.testing.assert_array_equal(fs.getNode("distortion_coefficients").mat().ravel(), CAMERA.dist)
    assert fs.getNode("image_width").real() == 1920 and fs.getNode("image_height").real() == 1200
    assert fs.getNode("avg_reprojection_error").real() == pytest.approx(0.21)


def _parse_ros_yaml(text: str) -> dict:
    """The flat two-level YAML ROS camera_info files use (enough for this test)."""
    doc: dict = {}
    key = None
    for line in text.splitlines():
        name, _, value = line.strip().partition(":")
        value = value.strip()
        if not line.startswith(" "):
            key = name
            doc[key] = value if value else {}
        else:
            doc[key][name] = json.loads(value)
    return doc


def test_ros_camera_info_export_has_the_ros_fields(tmp_path: Path) -> None:
    path = tmp_path / "camera.yaml"
    export_camera(path, CAMERA, "ros-camera-info", camera_name="left")
    doc = _parse_ros_yaml(path.read_text())
    assert doc["image_width"] == "1920" and doc["camera_name"] == "left"
    assert doc["distortion_model"] == "plumb_bob"
    np.testing.assert_array_equal(np.reshape(doc["camera_matrix"]["data"], (3, 3)), CAMERA.K)
    assert doc["distortion_coefficients"]["cols"] == 5
    np.testing.assert_array_equal(doc["rectification_matrix"]["data"], np.eye(3).ravel())
    P = np.reshape(doc["projection_matrix"]["data"], (3, 4))
    np.testing.assert_array_equal(P[:, :3], CAMERA.K)
    rational = CameraModel(CAMERA.K, np.arange(8) * 0.01, CAMERA.image_size)
    assert "distortion_model: rational_polynomial" in ros_camera_info_yaml(rational)


def test_unknown_export_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="unknown export format 'matlab'"):
        export_camera(tmp_path / "x", CAMERA, "matlab")
