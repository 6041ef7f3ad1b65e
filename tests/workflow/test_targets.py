"""The stored form of every board a step may use: round trips and clear refusals."""

from __future__ import annotations

import pytest

from calbench.errors import InvalidInputError
from calbench.vision.targets import CharucoTarget, Checkerboard, CircleGrid, DotGrid
from calbench.workflow.procedures import FULL
from calbench.workflow.targets import (
    check_board_setting,
    module_board,
    seed_board,
    target_from_dict,
    target_to_dict,
)


@pytest.mark.parametrize(
    "board",
    [
        Checkerboard(9, 6, 0.08),
        DotGrid(17, 13, 0.05, 0.008),
        CharucoTarget(5, 7, 0.04, 0.02, "DICT_6X6_250"),
        CircleGrid(4, 11, 0.02, asymmetric=True),
        CircleGrid(10, 10, 0.025, asymmetric=False, dot_radius=0.006),
    ],
)
def test_every_board_round_trips(board) -> None:
    assert target_from_dict(target_to_dict(board)) == board


def test_bad_stored_boards_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="unknown board kind 'hexagons'"):
        target_from_dict({"kind": "hexagons"})
    with pytest.raises(InvalidInputError, match="incomplete"):
        target_from_dict({"kind": "charuco", "cols": 5, "rows": 7, "square": 0.04})
    with pytest.raises(InvalidInputError, match="smaller than the square"):
        target_from_dict({"kind": "charuco", "cols": 5, "rows": 7, "square": 0.04,
                          "marker": 0.05})


def test_a_module_board_setting_is_checked_and_stored_in_its_canonical_form() -> None:
    got = check_board_setting({"kind": "charuco", "cols": 8, "rows": 6, "square": 0.07,
                               "marker": 0.052, "dictionary": "DICT_4X4_50"})
    assert got == target_to_dict(CharucoTarget(8, 6, 0.07, 0.052, "DICT_4X4_50"))
    assert check_board_setting({"kind": "acircles", "cols": 7, "rows": 5, "square": 0.05}) == {
        "kind": "acircles", "cols": 7, "rows": 5, "square": 0.05, "dot_radius": None}


@pytest.mark.parametrize(("setting", "match"), [
    ([1, 2], "JSON object with a kind"),
    ({"kind": "hexagons"}, "unknown board kind"),
    ({"kind": "checkerboard", "cols": 9, "rows": 6, "square": 0.08, "colour": "red"},
     "no field colour"),
    ({"kind": "checkerboard", "cols": 9.5, "rows": 6, "square": 0.08}, "cols must be a whole"),
    ({"kind": "checkerboard", "cols": 9, "rows": 6, "square": -0.08}, "square must be a length"),
    ({"kind": "checkerboard", "cols": 9, "rows": 6, "square": 80}, "0 < square < 1"),
    ({"kind": "checkerboard", "cols": 9, "rows": 6}, "square must be a length"),
    ({"kind": "charuco", "cols": 8, "rows": 6, "square": 0.07, "marker": 0.08,
      "dictionary": "DICT_4X4_50"}, "smaller than the square"),
    ({"kind": "charuco", "cols": 8, "rows": 6, "square": 0.07, "marker": 0.05,
      "dictionary": "DICT_5X5_7"}, "unknown ArUco dictionary"),
    ({"kind": "dotgrid", "cols": 1, "rows": 13, "square": 0.05}, "at least 2 rows"),
    ({"kind": "circles", "cols": 100, "rows": 100, "square": 0.01}, "at most 2000"),
])
def test_bad_module_board_settings_are_refused_naming_the_problem(setting, match) -> None:
    with pytest.raises(InvalidInputError, match=match):
        check_board_setting(setting)


def test_a_module_without_a_board_setting_uses_the_seeds_checkerboard() -> None:
    assert module_board({}) == Checkerboard()
    assert module_board({"checkerboard": "9x6 80 mm", "dotgrid": "17x13"}) == Checkerboard()
    assert seed_board("dotgrid") == DotGrid() and seed_board("checkerboard") == Checkerboard()


def test_the_instructions_name_the_modules_board_and_what_a_view_must_show() -> None:
    intrinsics, stereo = FULL.step("intrinsics"), FULL.step("stereo")
    seed = intrinsics.text(Checkerboard())
    assert seed.startswith("Install the checkerboard (A1, 80 mm squares, 9x6 vertices) on the "
                           "constraint plate.")
    assert "each camera sees the whole board)" in seed and "ChArUco" not in seed
    charuco = intrinsics.text(CharucoTarget(8, 6, 0.07, 0.052, "DICT_4X4_50"))
    assert charuco.startswith("Install the ChArUco board (8x6 squares of 70 mm, 52 mm markers "
                              "of DICT_4X4_50) on the constraint plate.")
    assert "sees at least 6 of the board's corners" in charuco
    assert "reach the edges of each image" in charuco
    grid = intrinsics.text(CircleGrid(7, 5, 0.05, asymmetric=True))
    assert "Install the asymmetric circle grid (7x5 circles, 50 mm spacing)" in grid
    assert stereo.text(CharucoTarget()).startswith("Replace the ChArUco board by the board with")
