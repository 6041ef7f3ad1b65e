"""Circle-grid detection: ROS-Industrial's real 10x10 grid (origin dot), rendered symmetric and
asymmetric grids, and the wrong grid size."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render_boards import render_board
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import detect_board, detect_circlegrid
from calbench.vision.intrinsics import centroid_offsets
from calbench.vision.targets import CircleGrid
from shared_data import SHARED_DATA

ROSI = SHARED_DATA / "rosi-circlegrid-10x10-eye-in-hand" / "images"
ROSI_GRID = CircleGrid(10, 10, 0.025, asymmetric=False)
CAMERA = CameraModel(
    np.array([[520.0, 0, 322.0], [0, 518.0, 236.0], [0, 0, 1]]),
    np.array([-0.25, 0.08, 0.0005, -0.0003, 0.0]),
    (640, 480),
)
POSE = from_rotvec_t(np.array([0.3, -0.35, 0.1]), np.array([0.01, 0.0, 0.45]))


def _rosi(k: int) -> np.ndarray:
    img = cv2.imread(str(ROSI / f"{k}.png"))
    if img is None:
        pytest.skip(f"{ROSI} not available")
    return img


def _origin_dot(img: np.ndarray, uv: np.ndarray) -> int:
    """Index of the grid corner whose dark component is largest (README's recipe)."""
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    _, mask = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    corners = [0, 9, 90, 99]
    labs = [labels[int(round(uv[k, 1])), int(round(uv[k, 0]))] for k in corners]
    areas = [stats[lab, 4] if lab else 0 for lab in labs]  # label 0: the paper (a faint dot)
    return corners[int(np.argmax(areas))]


def test_the_rosi_grid_is_found_in_every_view_ordered_from_its_origin_dot() -> None:
    for k in range(15):
        det = detect_board(_rosi(k), ROSI_GRID)
        assert det.found, (k, det.reason)
        assert det.image_points.shape == (100, 2)
        assert _origin_dot(_rosi(k), det.image_points) == 0, k
        # right-handed in the image: x along a row, y down the columns
        p = det.image_points
        e1, e2 = p[1] - p[0], p[10] - p[0]
        assert e1[0] * e2[1] - e1[1] * e2[0] > 0


@pytest.mark.parametrize("asymmetric", [False, True])
def test_a_rendered_grid_is_found_at_its_dots_centroids(asymmetric: bool) -> None:
    board = CircleGrid(4, 11, 0.02, True) if asymmetric else CircleGrid(7, 6, 0.03, False)
    img = render_board(CAMERA, board, POSE, supersample=3, noise_std=1.0)
    det = detect_circlegrid(img, board)
    assert det.found and len(det.ids) == board.n_points
    truth = project_points(CAMERA, det.object_points, POSE)
    # the detector measures the centroid of each imaged disc; with its bias removed the
    # centres agree with the projections to a few hundredths of a pixel
    bias = centroid_offsets(CAMERA, POSE, det.object_points, board.radius)
    raw, fixed = det.image_points - truth, det.image_points - bias - truth
    assert np.sqrt(np.mean(np.sum(fixed**2, axis=1))) < 0.06
    assert np.abs(fixed.mean(axis=0)).max() < 0.02
    assert np.abs(raw.mean(axis=0)).max() > np.abs(fixed.mean(axis=0)).max()


@pytest.mark.parametrize("rows", [11, 10])
def test_an_asymmetric_grid_is_never_mislabelled(rows: int) -> None:
    """Odd rows: one labelling, whichever way the board is turned. Even rows: a half turn maps
    the grid onto itself, point 0 is then the one nearer the top-left; OpenCV may label such a
    grid inconsistently, which is refused rather than passed on."""
    board = CircleGrid(4, rows, 0.02, True)
    T = from_rotvec_t(np.array([0.0, 0.0, np.pi]), np.zeros(3))
    T[:3, 3] = POSE[:3, 3]
    for pose in (POSE, T):
        det = detect_circlegrid(render_board(CAMERA, board, pose, supersample=2), board)
        if rows % 2 == 0 and not det.found:
            assert "do not form the grid" in det.reason
            continue
        assert det.found
        truth = project_points(CAMERA, board.object_points(), pose)
        d_truth = np.abs(det.image_points - truth).max()
        if rows % 2:
            assert d_truth < 0.5
        else:
            d_flip = np.abs(det.image_points - truth[::-1]).max()
            assert min(d_truth, d_flip) < 0.5
            assert np.hypot(*det.image_points[0]) < np.hypot(*det.image_points[-1])


@pytest.mark.parametrize(
    ("board", "says"),
    [
        (CircleGrid(9, 10, 0.025, False), "dots continue beyond the 9x10 grid"),
        (CircleGrid(11, 10, 0.025, False), "11x10 symmetric circle grid has 110"),
        (CircleGrid(4, 11, 0.025, True), "asymmetric circle grid has 44"),
    ],
)
def test_the_wrong_grid_size_is_refused_with_what_was_seen(board: CircleGrid, says: str) -> None:
    det = detect_board(_rosi(0), board)
    assert not det.found and "board not found" in det.reason and says in det.reason


def test_no_dots_in_the_image() -> None:
    det = detect_board(np.full((480, 640, 3), 200, np.uint8), ROSI_GRID)
    assert not det.found and det.reason == "board not found: no dark dots in the image"
