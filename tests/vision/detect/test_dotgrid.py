"""Dot-grid detection: ordering under perspective, missing and spurious dots, rendered views."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.hardware.sim import render
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import common_dots, detect_dotgrid
from calbench.vision.intrinsics import calibrate_intrinsics
from calbench.vision.targets import DotGrid

BOARD = DotGrid(cols=11, rows=8, pitch=0.05)
# a strong perspective: the far side of the board is 40 % shorter than the near side
H = np.array([[480.0, 60.0, 320.0], [-40.0, 420.0, 210.0], [0.35, 0.12, 1.0]])


def _draw(H: np.ndarray, skip=(), extra=(), size=(640, 480)) -> tuple[np.ndarray, np.ndarray]:
    img = np.full((size[1], size[0], 3), 235, np.uint8)
    xy = BOARD.object_points()[:, :2] / BOARD.pitch / 10.0
    uv = cv2.perspectiveTransform(xy.reshape(-1, 1, 2), H).reshape(-1, 2)
    for k, (u, v) in enumerate(uv):
        if k not in skip:
            cv2.circle(
                img, (round(u * 16), round(v * 16)), 16 * 6, (20, 20, 20), -1, cv2.LINE_AA, shift=4
            )
    for u, v in extra:
        cv2.circle(
            img, (round(u * 16), round(v * 16)), 16 * 6, (20, 20, 20), -1, cv2.LINE_AA, shift=4
        )
    return img, uv


def test_perspective_with_missing_and_spurious_dots_is_ordered() -> None:
    missing = {0, 17, 60, 87}
    img0, uv = _draw(H)
    spurious = [(uv[5] + uv[6]) / 2 + [0, 3], (uv[40] + uv[51]) / 2, (600.0, 40.0), (25.0, 450.0)]
    img, uv = _draw(H, skip=missing, extra=spurious)
    det = detect_dotgrid(img, BOARD)
    assert det.found, det.reason
    assert set(det.indices) == set(range(BOARD.n_points)) - missing
    assert np.max(np.linalg.norm(det.points - uv[det.indices], axis=1)) < 0.1
    off_grid = [r for r in det.rejected if r.reason == "not on the grid"]
    assert len(off_grid) == 4
    assert det.object_points(BOARD).shape == (BOARD.n_points - 4, 3)


def test_image_rotated_by_half_a_turn_keeps_dot_zero_at_the_top_left() -> None:
    img, uv = _draw(H)
    det = detect_dotgrid(cv2.rotate(img, cv2.ROTATE_180), BOARD)
    assert det.found
    # dot 0 is found and is the detected dot nearest the image's top-left corner
    assert det.indices[0] == 0
    assert np.argmin(np.linalg.norm(det.points, axis=1)) == 0
    # the same physical dots, read upside down: index k goes to index N - 1 - k
    rotated = np.array([639.0, 479.0]) - uv[::-1]
    assert np.max(np.linalg.norm(det.points - rotated[det.indices], axis=1)) < 0.1


def test_hidden_column_makes_the_placement_ambiguous() -> None:
    last_column = {r * BOARD.cols + BOARD.cols - 1 for r in range(BOARD.rows)}
    img, _ = _draw(H, skip=last_column)
    det = detect_dotgrid(img, BOARD)
    assert not det.found
    assert "whole row or column" in det.reason


def test_blank_image_reports_too_few_dots_and_bad_input_is_refused() -> None:
    det = detect_dotgrid(np.full((100, 100), 200, np.uint8), BOARD)
    assert not det.found and "dots found" in det.reason
    with pytest.raises(InvalidInputError, match="uint8"):
        detect_dotgrid(np.zeros((10, 10), np.float32), BOARD)


def test_rendered_stereo_views_give_subpixel_dots_in_both_cameras() -> None:
    cam = CameraModel(
        K=np.array([[560.0, 0, 320], [0, 560.0, 240], [0, 0, 1]]),
        dist=np.array([-0.1, 0.02, 0, 0, 0]),
        image_size=(640, 480),
    )
    board = DotGrid()  # the seed's 17 x 13 at 50 mm
    T_r_l = from_rotvec_t([0.0, -0.03, 0.0], [-0.1, 0.0, 0.0])
    T_r_g = from_rotvec_t([0.25, -0.3, 0.1], [0.02, 0.0, 1.25])
    dets = []
    for T in (invert(T_r_l) @ T_r_g, T_r_g):
        img = render.render_target(cam, board, T, noise_std=2.0, rng=np.random.default_rng(0))
        det = detect_dotgrid(img, board)
        assert det.found and len(det.indices) == board.n_points
        truth = project_points(cam, board.object_points(), T)[det.indices]
        err = np.linalg.norm(det.points - truth, axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.1
        dets.append(det)
    keep = np.ones(board.n_points, bool)
    keep[[3, 50]] = False  # dots one camera missed
    partial = replace(dets[1], points=dets[1].points[keep], indices=dets[1].indices[keep])
    obj, u_l, u_r = common_dots(dets[0], partial, board)
    assert len(obj) == board.n_points - 2
    assert np.allclose(u_r, project_points(cam, obj, T_r_g), atol=0.3)
    assert np.allclose(u_l, project_points(cam, obj, invert(T_r_l) @ T_r_g), atol=0.3)


ROSI_GRID = "rosi-circlegrid-10x10-eye-in-hand"


def _dot_size(gray: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    """Area of the dark blob at p (2,) by Otsu's threshold of a window reaching half-way to its
    neighbour q (2,), over the squared spacing |q - p| (perspective scales both)."""
    step = float(np.linalg.norm(q - p))
    h = int(round(0.5 * step))
    x, y = int(round(p[0])), int(round(p[1]))
    win = gray[max(y - h, 0) : y + h + 1, max(x - h, 0) : x + h + 1]
    _, blob = cv2.threshold(win, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(blob, connectivity=8)
    centre = labels[min(y, h), min(x, h)]
    return float(stats[centre, cv2.CC_STAT_AREA]) / step**2


def test_reads_the_rosi_circle_grid_photos_like_opencv_with_the_big_dot_as_dot_0(
    shared_data,
) -> None:
    """The 15 ROS-Industrial photos (a dark textured mat around the paper, grey dots, a larger
    origin dot): calbench's detector against cv2.findCirclesGrid and the data set's intrinsics."""
    folder = shared_data / ROSI_GRID
    ref = json.loads((folder / "reference_opencv_results.json").read_text())
    ref = ref["spacing_0.025"]["opencv-python-headless 5.1.0.95"]["intrinsics"]
    board = DotGrid(10, 10, 0.025)
    objs, dots = [], []
    for i in range(15):
        image = cv2.imread(str(folder / "images" / f"{i}.png"))
        det = detect_dotgrid(image, board, origin_mark=True)
        assert det.found, (i, det.reason)
        # every dot but the origin dot of view 2, cut by the image border
        assert len(det.indices) == (99 if i == 2 else 100), (i, len(det.indices))
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        ok, cv_centres = cv2.findCirclesGrid(gray, (10, 10), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        assert ok
        d = np.linalg.norm(det.points[:, None] - cv_centres.reshape(1, -1, 2), axis=2).min(axis=1)
        assert d.max() < 0.3, (i, d.max())  # two centroid estimators: up to 0.23 px apart
        if det.indices[0] == 0:  # dot 0 is the big dot, twice the diameter: measured in a
            # window of its own, 3.5-5 times any other corner's area (over 2.5 asserted)
            at = {int(k): p for k, p in zip(det.indices, det.points, strict=True)}
            size = [_dot_size(gray, at[k], at[n]) for k, n in ((0, 1), (9, 8), (90, 91), (99, 98))]
            assert size[0] > 2.5 * max(size[1:]), (i, size)
        else:
            assert i == 2  # its big dot is cut by the image border
        objs.append(board.object_points()[det.indices])
        dots.append(det.points)
    result = calibrate_intrinsics(objs, dots, (640, 480))
    assert result.rejected == ()
    # OpenCV's own detections give the reference; calbench's move it by under 1 std (0.2-0.9)
    for k in ("fx", "fy", "cx", "cy"):
        assert abs(getattr(result.camera, k) - ref[k]) < 2 * result.std[k], k
    assert result.rms_px < ref["rms"] + 0.01
