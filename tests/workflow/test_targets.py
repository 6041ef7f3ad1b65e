"""The stored form of every board a step may use: round trips and clear refusals."""

from __future__ import annotations

import pytest

from calbench.errors import InvalidInputError
from calbench.vision.targets import CharucoTarget, Checkerboard, CircleGrid, DotGrid
from calbench.workflow.targets import target_from_dict, target_to_dict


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
