"""Dot-grid detection: ordering under perspective, missing and spurious dots, rendered views."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.hardware.sim import render
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import common_dots, detect_dotgrid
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
