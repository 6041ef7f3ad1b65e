"""Intrinsics from the boards people own: the real ChArUco photos and ROS-I circle grid against
their references, and rendered ChArUco (with partial views) and circle-grid views through a known
camera against the truth and against OpenCV's own pipeline on the same images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.hardware.sim.render_boards import partial_view, render_views
from calbench.hardware.sim.views import board_views
from calbench.vision.camera import CameraModel
from calbench.vision.detect import detect_board, opencv_calibrate, opencv_detect
from calbench.vision.intrinsics import calibrate_intrinsics
from calbench.vision.stereo import calibrate_camera_views
from calbench.vision.targets import CharucoTarget, CircleGrid, dot_radius
from shared_data import SHARED_DATA

CHARUCO = SHARED_DATA / "opencv-charuco-5x7"
ROSI = SHARED_DATA / "rosi-circlegrid-10x10-eye-in-hand" / "images"
PUBLISHED_K = np.array([[452.511, 0, 317.703], [0, 456.767, 277.752], [0, 0, 1]])
PUBLISHED_DIST = np.array([0.121369, -1.085466, 0.000118, -0.000462, 2.954259])
TRUTH = CameraModel(
    np.array([[520.0, 0, 322.0], [0, 518.0, 236.0], [0, 0, 1]]),
    np.array([-0.25, 0.08, 0.0005, -0.0003, 0.0]),
    (640, 480),
)


def _images(paths) -> list[np.ndarray]:
    images = [cv2.imread(str(p)) for p in paths]
    if any(im is None for im in images):
        pytest.skip("shared data not available")
    return images


def _pnp_rms(obj: np.ndarray, uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> float:
    _, rvec, tvec = cv2.solvePnP(obj, uv, K, dist)
    _, rvec, tvec = cv2.solvePnP(obj, uv, K, dist, rvec, tvec, True)
    proj = cv2.projectPoints(obj, rvec, tvec, K, dist)[0].reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum((proj - uv) ** 2, axis=1))))


def test_the_real_charuco_photos_reproject_as_well_as_the_published_intrinsics() -> None:
    board = CharucoTarget(5, 7, 0.04, 0.02, "DICT_6X6_250")
    dets = [detect_board(im, board) for im in _images(sorted(CHARUCO.glob("img_0*.jpg")))]
    obj, uv = [d.object_points for d in dets], [d.image_points for d in dets]
    # Four views leave f and the principal point poorly determined (README): from Zhang's
    # closed form the bundle slides into a valley (cy < 0) that the observability check
    # refuses; calibrate_intrinsics then starts again from a centred camera and finds OpenCV's
    # minimum, as it does from any nominal camera
    res = calibrate_intrinsics(obj, uv, (640, 480))
    nominal = CameraModel(np.array([[500.0, 0, 319.5], [0, 500, 239.5], [0, 0, 1]]), np.zeros(5),
                          (640, 480))  # fmt: skip
    again = calibrate_intrinsics(obj, uv, (640, 480), initial=nominal)
    np.testing.assert_allclose(res.camera.K, again.camera.K, atol=0.05)
    assert res.rms_px < 0.25
    assert abs(res.camera.fx / 452.511 - 1) < 0.025 and abs(res.camera.fy / 456.767 - 1) < 0.025
    assert abs(res.camera.cx - 317.703) < 5 and abs(res.camera.cy - 277.752) < 5
    for o, u in zip(obj, uv, strict=True):
        ours = _pnp_rms(o, u, res.camera.K, res.camera.dist)
        published = _pnp_rms(o, u, PUBLISHED_K, PUBLISHED_DIST)
        assert ours < 0.3 and ours <= published + 0.01


def test_the_rosi_circle_grid_matches_its_reference() -> None:
    board = CircleGrid(10, 10, 0.025, asymmetric=False)
    images = _images([ROSI / f"{k}.png" for k in range(15)])
    cal = calibrate_camera_views([detect_board(im, board).points() for im in images], (640, 480),
                                 dot_radius=dot_radius(board))  # fmt: skip
    res = cal.result
    assert len(cal.found) == 15 and res.rms_px < 0.3
    # reference: calibrateCamera on OpenCV's centres, RMS 0.186, fx 542.40 fy 543.54
    # cx 320.45 cy 226.11
    assert abs(res.camera.fx / 543 - 1) < 0.015 and abs(res.camera.fy / 543 - 1) < 0.015
    assert abs(res.camera.cx - 320.45) < 3 and abs(res.camera.cy - 226.11) < 3
    assert res.rms_px < 0.186  # the intensity-weighted centres fit better than the blob centres


def _k_error(K: np.ndarray) -> np.ndarray:
    return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]]) - np.array([520.0, 518.0, 322.0, 236.0])


@pytest.mark.parametrize(
    "board",
    [
        CharucoTarget(5, 7, 0.04, 0.02, "DICT_6X6_250"),
        CircleGrid(4, 11, 0.02, asymmetric=True),
        CircleGrid(7, 6, 0.03, asymmetric=False),
    ],
    ids=["charuco", "acircles", "circles"],
)
def test_rendered_views_recover_the_camera_no_worse_than_opencv(board) -> None:
    rng = np.random.default_rng(1)
    poses = board_views(TRUTH, board, 10, rng, distance=(0.35, 0.6), margin_px=40)
    if isinstance(board, CharucoTarget):  # partial views: corners out to the image's edges
        poses += [partial_view(poses[k], board, 0.6, np.pi / 2 * k) for k in range(1, 6)]
    images = render_views(TRUTH, board, poses, noise_std=1.0, seed=2)
    dets = [detect_board(im, board) for im in images]
    if isinstance(board, CharucoTarget):
        partial = [d for d in dets[10:] if d.found]
        assert sum(len(d.ids) < board.n_points for d in partial) >= 3
    cal = calibrate_camera_views([d.points() for d in dets], TRUTH.image_size,
                                 dot_radius=dot_radius(board))  # fmt: skip
    std = np.array([cal.result.std[k] for k in ("fx", "fy", "cx", "cy")])
    err = _k_error(cal.result.camera.K)
    assert np.all(np.abs(err) < 4 * std), (err, std)  # within the bound the noise sets
    _, K_cv, _, n_cv = opencv_calibrate([opencv_detect(im, board) for im in images],
                                        TRUTH.image_size)  # fmt: skip
    assert len(cal.found) >= n_cv - 1
    # no worse than OpenCV's own pipeline, up to the predicted std (one draw of the noise)
    ours, theirs = np.linalg.norm(err), np.linalg.norm(_k_error(K_cv))
    assert ours <= theirs + np.linalg.norm(std), (err, _k_error(K_cv), std)
