"""Intrinsics (Zhang + LM): synthetic truth within the predicted std, OpenCV parity, real data,
model selection, outliers and degenerate inputs."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import from_rotvec_t
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import detect_chessboard
from calbench.vision.intrinsics import (
    calibrate_intrinsics,
    homography_dlt,
    initial_estimate,
    zhang_closed_form,
)
from calbench.vision.targets import Checkerboard
from shared_data import SHARED_DATA

DATA = SHARED_DATA
BOARD = Checkerboard()
K_TRUE = np.array([[1400.0, 0, 960.0], [0, 1405.0, 600.0], [0, 0, 1]])
CAMERA = CameraModel(K_TRUE, [-0.25, 0.1, 0.001, -0.0005, 0.0], (1920, 1200))


def board_poses(n: int, rng: np.random.Generator, camera: CameraModel = CAMERA, tilt=0.6):
    """n poses T_c_g with the whole board inside the image, tilted up to `tilt` rad."""
    obj = BOARD.object_points()
    w, h = camera.image_size
    poses = []
    while len(poses) < n:
        rv = np.append(rng.uniform(-tilt, tilt, 2), rng.uniform(-0.3, 0.3))
        z = rng.uniform(1.2, 2.5)
        T = from_rotvec_t(rv, [rng.uniform(-0.4, 0.4) * z, rng.uniform(-0.25, 0.25) * z, z])
        uv = project_points(camera, obj, T)
        if uv.min() > 5 and uv[:, 0].max() < w - 5 and uv[:, 1].max() < h - 5:
            poses.append(T)
    return poses


def observe(poses, rng, camera: CameraModel = CAMERA, noise=0.2):
    obj = BOARD.object_points()
    return [obj] * len(poses), [
        project_points(camera, obj, T) + rng.normal(0, noise, (len(obj), 2)) for T in poses
    ]


def intrinsics_of(camera: CameraModel) -> np.ndarray:
    return np.array([camera.fx, camera.fy, camera.cx, camera.cy])


def test_homography_and_closed_form_are_exact_without_noise() -> None:
    rng = np.random.default_rng(0)
    pinhole = CameraModel(K_TRUE, np.zeros(5), CAMERA.image_size)
    objs, imgs = observe(board_poses(6, rng, pinhole), rng, pinhole, noise=0.0)
    Hs = [homography_dlt(o[:, :2], u) for o, u in zip(objs, imgs, strict=True)]
    for o, u, H in zip(objs, imgs, Hs, strict=True):
        p = (H @ np.column_stack([o[:, :2], np.ones(len(o))]).T).T
        np.testing.assert_allclose(p[:, :2] / p[:, 2:], u, atol=1e-6)
    np.testing.assert_allclose(zhang_closed_form(Hs), K_TRUE, rtol=1e-6, atol=1e-4)
    K, _, _ = initial_estimate(objs, imgs, pinhole.image_size)
    np.testing.assert_allclose(K, K_TRUE, rtol=1e-6, atol=1e-4)


@pytest.mark.parametrize("distortion", ["k1k2p1p2k3", "auto"])
def test_recovers_synthetic_truth_within_predicted_std(distortion: str) -> None:
    rng = np.random.default_rng(1)
    poses = board_poses(30, rng)
    result = calibrate_intrinsics(*observe(poses, rng), CAMERA.image_size, distortion=distortion)
    err = intrinsics_of(result.camera) - intrinsics_of(CAMERA)
    std = np.array([result.std[k] for k in ("fx", "fy", "cx", "cy")])
    assert np.all(np.abs(err) < 4 * std), (err, std)
    dist_err = result.camera.dist - CAMERA.dist
    assert np.all(np.abs(dist_err) <= 4 * np.array(result.std["dist"]) + 1e-12)
    # OpenCV's RMS: sqrt(mean |r|^2) over points, sqrt(2) x 0.2 px less the fitted dof.
    assert 0.26 < result.rms_px < 0.29
    assert len(result.T_c_g) == 30 and result.rejected == ()
    for T_est, T_true in zip(result.T_c_g, poses, strict=True):
        assert np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]) < 0.005


def test_predicted_std_matches_spread_over_seeds_and_beats_opencv() -> None:
    rng = np.random.default_rng(2)
    poses = board_poses(15, rng)
    ours, cv, predicted = [], [], []
    for _ in range(20):
        objs, imgs = observe(poses, rng)
        result = calibrate_intrinsics(objs, imgs, CAMERA.image_size)
        ours.append(intrinsics_of(result.camera))
        predicted.append([result.std[k] for k in ("fx", "fy", "cx", "cy")])
        _, K, _, _, _ = cv2.calibrateCamera(
            [o.astype(np.float32) for o in objs],
            [u.astype(np.float32) for u in imgs],
            CAMERA.image_size,
            None,
            None,
        )
        cv.append([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
    truth = intrinsics_of(CAMERA)
    spread = np.std(np.array(ours), axis=0, ddof=1)
    ratio = spread / np.mean(predicted, axis=0)
    # 20 draws estimate a std to about +-16 % (1 sigma).
    assert np.all((ratio > 0.55) & (ratio < 1.6)), ratio
    mse_ours = np.mean((np.array(ours) - truth) ** 2, axis=0)
    mse_cv = np.mean((np.array(cv) - truth) ** 2, axis=0)
    assert np.all(mse_ours <= 1.05 * mse_cv), (mse_ours, mse_cv)


def test_std_agrees_with_opencv_calibrate_camera_extended() -> None:
    rng = np.random.default_rng(3)
    objs, imgs = observe(board_poses(20, rng), rng)
    result = calibrate_intrinsics(objs, imgs, CAMERA.image_size, distortion="k1k2p1p2k3")
    out = cv2.calibrateCameraExtended(
        [o.astype(np.float32) for o in objs],
        [u.astype(np.float32) for u in imgs],
        CAMERA.image_size,
        None,
        None,
    )
    K, dist, std_cv = out[1], out[2].ravel(), out[5].ravel()
    np.testing.assert_allclose(
        intrinsics_of(result.camera), [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], atol=0.01
    )
    np.testing.assert_allclose(result.camera.dist, dist[:5], atol=1e-5)
    ours = [result.std[k] for k in ("fx", "fy", "cx", "cy")] + result.std["dist"]
    np.testing.assert_allclose(ours, std_cv[:9], rtol=0.03)


def test_auto_frees_k3_only_when_the_lens_needs_it() -> None:
    rng = np.random.default_rng(4)
    poses = board_poses(30, rng)
    assert calibrate_intrinsics(*observe(poses, rng), CAMERA.image_size).distortion_model in (
        "k1k2p1p2",
    )
    strong = CameraModel(K_TRUE, [-0.3, 0.2, 0.001, -0.0005, -0.3], CAMERA.image_size)
    result = calibrate_intrinsics(*observe(poses, rng, strong), CAMERA.image_size)
    assert result.distortion_model == "k1k2p1p2k3"
    assert abs(result.camera.dist[4] + 0.3) < 4 * result.std["dist"][4]


def test_rational_model_recovers_a_rational_lens() -> None:
    rng = np.random.default_rng(5)
    lens = CameraModel(K_TRUE, [0.3, -0.1, 0.0005, 0.0002, 0.0, 0.6, -0.05, 0.0], (1920, 1200))
    poses = board_poses(30, rng, lens)
    objs, imgs = observe(poses, rng, lens)
    result = calibrate_intrinsics(objs, imgs, lens.image_size, distortion="rational")
    assert len(result.camera.dist) == 8
    err = intrinsics_of(result.camera) - intrinsics_of(lens)
    std = np.array([result.std[k] for k in ("fx", "fy", "cx", "cy")])
    assert np.all(np.abs(err) < 4 * std), (err, std)


def test_outlier_view_is_rejected_with_a_reason() -> None:
    rng = np.random.default_rng(6)
    objs, imgs = observe(board_poses(12, rng), rng)
    imgs[4] = imgs[4].copy()
    imgs[4][10] += (8.0, -6.0)
    result = calibrate_intrinsics(objs, imgs, CAMERA.image_size)
    assert [i for i, _ in result.rejected] == [4]
    assert "per-view RMS" in result.rejected[0][1]
    assert 4 not in result.used and len(result.T_c_g) == 11
    assert result.rms_px < 0.29


def test_too_few_views_is_a_clear_error() -> None:
    rng = np.random.default_rng(7)
    objs, imgs = observe(board_poses(2, rng), rng)
    with pytest.raises(DegenerateDataError, match="at least 3 usable views"):
        calibrate_intrinsics(objs, imgs, CAMERA.image_size)


def test_views_facing_the_camera_squarely_are_degenerate() -> None:
    rng = np.random.default_rng(8)
    objs, imgs = observe(board_poses(10, rng, tilt=0.0), rng)
    with pytest.raises(DegenerateDataError, match="squarely"):
        calibrate_intrinsics(objs, imgs, CAMERA.image_size)


def test_bad_input_shapes_and_model_names_are_refused() -> None:
    rng = np.random.default_rng(9)
    objs, imgs = observe(board_poses(3, rng), rng)
    with pytest.raises(InvalidInputError, match="view 1: 54 object points but 53"):
        calibrate_intrinsics(objs, [imgs[0], imgs[1][:-1], imgs[2]], CAMERA.image_size)
    with pytest.raises(InvalidInputError, match="unknown distortion model 'fisheye'"):
        calibrate_intrinsics(objs, imgs, CAMERA.image_size, distortion="fisheye")
    with pytest.raises(InvalidInputError, match="planar"):
        calibrate_intrinsics([o + [0, 0, 0.1] for o in objs], imgs, CAMERA.image_size)


def _real_views(pattern: str, board: Checkerboard):
    files = sorted((DATA / pattern.split("/")[0]).glob(pattern.split("/")[1]))
    images = [cv2.imread(str(f)) for f in files]
    detections = [detect_chessboard(img, board) for img in images]
    assert all(d.found for d in detections)
    corners = [d.corners for d in detections]
    h, w = images[0].shape[:2]
    return [board.object_points()] * len(corners), corners, (w, h)


def _reference(folder: str) -> dict:
    doc = json.loads((DATA / folder / "reference_opencv_results.json").read_text())
    return doc["opencv-python-headless 5.1.0.95"]


@pytest.mark.usefixtures("shared_data")
def test_real_opencv_left_camera_matches_reference() -> None:
    ref = _reference("opencv-stereo-chessboard-9x6")["all14"]["left"]
    objs, imgs, size = _real_views("opencv-stereo-chessboard-9x6/left*.jpg", Checkerboard(9, 6, 1))
    result = calibrate_intrinsics(objs, imgs, size)
    # The data README's tolerances: f within 1 %, principal point within 3 px.
    assert abs(result.camera.fx - ref["fx"]) < 0.01 * ref["fx"]
    assert abs(result.camera.fy - ref["fy"]) < 0.01 * ref["fy"]
    assert abs(result.camera.cx - ref["cx"]) < 3 and abs(result.camera.cy - ref["cy"]) < 3
    assert 0.1 < result.rms_px <= ref["rms"] and len(result.used) == 14


@pytest.mark.usefixtures("shared_data")
def test_real_learning_opencv_12x12_matches_reference() -> None:
    ref = _reference("learning-opencv-chessboard-12x12")
    board = Checkerboard(12, 12, 1)
    objs, imgs, size = _real_views("learning-opencv-chessboard-12x12/*.jpg", board)
    result = calibrate_intrinsics(objs, imgs, size)
    assert abs(result.camera.fx - ref["fx"]) < 0.01 * ref["fx"]
    assert abs(result.camera.fy - ref["fy"]) < 0.01 * ref["fy"]
    assert abs(result.camera.cx - ref["cx"]) < 15 and abs(result.camera.cy - ref["cy"]) < 15
    assert 0.25 < result.rms_px < 0.45 and len(result.used) == 10


def test_calibrates_rendered_views_end_to_end() -> None:
    from calbench.hardware.sim.render import render_target

    camera = CameraModel(np.array([[700.0, 0, 321.0], [0, 700.0, 199.0], [0, 0, 1]]),
                         [-0.2, 0.08, 0.0005, -0.0003, 0.0], (640, 400))
    board = Checkerboard(9, 6, 0.04)
    rng = np.random.default_rng(10)
    corners, obj = [], board.object_points()
    while len(corners) < 10:
        rv = np.append(rng.uniform(-0.6, 0.6, 2), rng.uniform(-0.2, 0.2))
        z = rng.uniform(0.7, 1.1)
        T = from_rotvec_t(rv, [rng.uniform(-0.1, 0.1) * z, rng.uniform(-0.05, 0.05) * z, z])
        uv = project_points(camera, obj, T)
        if uv.min() < 25 or uv[:, 0].max() > 615 or uv[:, 1].max() > 375:
            continue
        image = render_target(camera, board, T, blur_sigma_px=0.7, noise_std=2.0, rng=rng)
        detection = detect_chessboard(image, board)
        assert detection.found, detection.reason
        corners.append(detection.corners)
    result = calibrate_intrinsics([obj] * 10, corners, camera.image_size)
    err = intrinsics_of(result.camera) - intrinsics_of(camera)
    std = np.array([result.std[k] for k in ("fx", "fy", "cx", "cy")])
    assert result.rms_px < 0.1 and result.rejected == ()
    assert np.all(np.abs(err) < 4 * std), (err, std)


@pytest.mark.usefixtures("shared_data")
def test_real_rosi_circle_grid_matches_reference() -> None:
    from calbench.vision.detect import canonical_order
    from calbench.vision.targets import DotGrid

    folder = "rosi-circlegrid-10x10-eye-in-hand"
    doc = json.loads((DATA / folder / "reference_opencv_results.json").read_text())
    ref = doc["spacing_0.025"]["opencv-python-headless 5.1.0.95"]["intrinsics"]
    centres = []
    for f in sorted((DATA / folder / "images").glob("*.png")):
        gray = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findCirclesGrid(gray, (10, 10), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        assert ok, f
        centres.append(canonical_order(c.reshape(10, 10, 2).astype(np.float64)))
    obj = DotGrid(10, 10, 0.025).object_points()
    result = calibrate_intrinsics([obj] * len(centres), centres, (640, 480))
    # Same detections as the reference run: the same minimum, to well within the std.
    got = intrinsics_of(result.camera)
    std = np.array([result.std[k] for k in ("fx", "fy", "cx", "cy")])
    assert np.all(np.abs(got - [ref["fx"], ref["fy"], ref["cx"], ref["cy"]]) < 0.1 * std)
    assert result.rms_px == pytest.approx(ref["rms"], abs=1e-3)
