"""The simulated fixture mounts any board a module uses and its rig renders it: a ChArUco
board's every third view is slid part way off the image and still detected by its ids, a
circle grid's views are detected whole."""

from __future__ import annotations

from calbench.hardware.sim import get_module
from calbench.hardware.sim.fixture import PARTIAL_EVERY, SimFixture
from calbench.vision.detect.board import detect_board
from calbench.vision.targets import CharucoTarget, CircleGrid

CHARUCO = CharucoTarget(8, 6, 0.07, 0.052, "DICT_4X4_50")


def _views(board, ks, n: int = 30):
    module = get_module("harvester", 41, "m1")
    fixture = SimFixture(module, 41)
    fixture.mount(board, height=module.plate.h_ref)
    assert module.plate.target == board
    out = []
    for k in ks:
        fixture.present_view(k, n)
        frame = module.rig.capture()
        out.append((detect_board(frame.left, board), detect_board(frame.right, board)))
    return out


def test_a_charuco_boards_partial_views_leave_the_image_and_are_still_found() -> None:
    whole, partial = _views(CHARUCO, [0, PARTIAL_EVERY - 1])
    assert all(d.found for d in whole + partial)
    assert sum(len(d.ids) for d in partial) < sum(len(d.ids) for d in whole)
    assert max(len(d.ids) for d in partial) < CHARUCO.n_points


def test_a_circle_grid_is_rendered_and_found_whole() -> None:
    board = CircleGrid(7, 5, 0.05, asymmetric=True)
    (left, right), = _views(board, [0])
    assert left.found and right.found and len(right.ids) == board.n_points
