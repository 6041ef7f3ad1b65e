"""ChArUco detection: the real OpenCV tutorial photos, rendered partial views, and bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render_boards import render_board
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import MIN_CORNERS, detect_board, detect_charuco
from calbench.vision.targets import CharucoTarget
from shared_data import SHARED_DATA

DATA = SHARED_DATA / "opencv-charuco-5x7"
BOARD = CharucoTarget(5, 7, 0.04, 0.02, "DICT_6X6_250")
CAMERA = CameraModel(
    np.array([[520.0, 0, 322.0], [0, 518.0, 236.0], [0, 0, 1]]),
    np.array([-0.25, 0.08, 0.0005, -0.0003, 0.0]),
    (640, 480),
)
POSE = from_rotvec_t(np.array([0.3, -0.35, 0.1]), np.array([0.01, 0.0, 0.45]))


def _photo(k: int) -> np.ndarray:
    img = cv2.imread(str(DATA / f"img_0{k}.jpg"))
    if img is None:
        pytest.skip(f"{DATA} not available")
    return img


def test_the_real_photos_give_all_24_corners_with_ids() -> None:
    for k in range(4):
        det = detect_board(_photo(k), BOARD)
        assert det.found and det.reason is None
        assert list(det.ids) == list(range(24))
        assert det.image_points.shape == (24, 2) and det.object_points.shape == (24, 3)
        np.testing.assert_allclose(det.object_points, BOARD.object_points())


def test_a_rendered_view_is_found_to_a_tenth_of_a_pixel() -> None:
    img = render_board(CAMERA, BOARD, POSE, supersample=3, noise_std=1.0)
    det = detect_charuco(img, BOARD)
    assert det.found and len(det.ids) == BOARD.n_points
    err = det.image_points - project_points(CAMERA, det.object_points, POSE)
    assert np.sqrt(np.mean(np.sum(err**2, axis=1))) < 0.15
    assert np.abs(err.mean(axis=0)).max() < 0.08


def test_a_partial_view_keeps_the_corners_it_sees_with_their_ids() -> None:
    # the board slid right: its left columns remain in the image
    T = POSE.copy()
    T[0, 3] += 0.25
    img = render_board(CAMERA, BOARD, T, supersample=3, noise_std=1.0)
    det = detect_charuco(img, BOARD)
    assert det.found and MIN_CORNERS <= len(det.ids) < BOARD.n_points
    truth = project_points(CAMERA, det.object_points, T)
    assert np.abs(det.image_points - truth).max() < 0.5
    assert np.all(det.image_points[:, 0] < 640)


def test_too_few_corners_are_refused_with_the_reason() -> None:
    T = POSE.copy()
    T[0, 3] += 0.30  # only a sliver of the board in the image
    det = detect_charuco(render_board(CAMERA, BOARD, T, supersample=2), BOARD)
    assert not det.found
    assert det.reason == f"only 5 ChArUco corners seen; a view needs at least {MIN_CORNERS}"


def test_collinear_corners_are_refused(monkeypatch) -> None:
    img = _photo(0)
    real = cv2.aruco.CharucoDetector.detectBoard

    def one_row(self, gray):  # keep only the first row of corners (ids 0-3) and one more
        corners, ids, mc, mi = real(self, gray)
        keep = np.isin(ids.ravel(), [0, 1, 2, 3])
        return corners[keep], ids[keep], mc, mi

    monkeypatch.setattr(cv2.aruco.CharucoDetector, "detectBoard", one_row)
    board = CharucoTarget(5, 7, 0.04, 0.02)
    import calbench.vision.detect.charuco as charuco

    monkeypatch.setattr(charuco, "MIN_CORNERS", 3)
    det = charuco.detect_charuco(img, board)
    assert not det.found and "lie on one line" in (det.reason or "")


def test_the_wrong_dictionary_says_what_the_image_shows() -> None:
    det = detect_board(_photo(1), CharucoTarget(5, 7, 0.04, 0.02, "DICT_4X4_50"))
    assert not det.found
    assert "wrong dictionary" in det.reason and "markers of DICT_6X6" in det.reason


@pytest.mark.parametrize(
    ("cols", "rows", "says"), [(4, 5, "ids up to 16"), (7, 5, "check --cols/--rows")]
)
def test_the_wrong_board_size_says_what_was_seen(cols: int, rows: int, says: str) -> None:
    det = detect_board(_photo(2), CharucoTarget(cols, rows, 0.04, 0.02))
    assert not det.found and "wrong board size" in det.reason and says in det.reason


def test_no_board_in_the_image() -> None:
    det = detect_board(np.full((480, 640, 3), 200, np.uint8), BOARD)
    assert not det.found and "no DICT_6X6_250 markers" in det.reason


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"marker": 0.04}, "smaller than the square"),
        ({"marker": 0.05}, "smaller than the square"),
        ({"dictionary": "DICT_6X6"}, "unknown ArUco dictionary"),
        ({"cols": 20, "rows": 20, "dictionary": "DICT_4X4_50"}, "choose a larger dictionary"),
    ],
)
def test_bad_boards_are_refused(kwargs, match: str) -> None:
    args = {"cols": 5, "rows": 7, "square": 0.04, "marker": 0.02, **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        CharucoTarget(**args)
