"""A module's settings that its technicians choose: the board they show the cameras in the
board-view steps (workflow/targets.py's stored form, e.g. {"kind": "charuco", "cols": 5,
"rows": 7, "square": 0.04, "marker": 0.02, "dictionary": "DICT_6X6_250"})."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body

from calbench.api.deps import DbDep
from calbench.api.security import role
from calbench.vision.targets import Board
from calbench.workflow import sessions
from calbench.workflow.targets import board_words, in_view_words, target_to_dict

router = APIRouter(prefix="/api/v1", tags=["modules"])
# Any JSON: check_board_setting says what is wrong with it in a technician's words
BoardBody = Annotated[Any, Body(examples=[
    {"kind": "charuco", "cols": 8, "rows": 6, "square": 0.07, "marker": 0.052,
     "dictionary": "DICT_4X4_50"}])]


def _board_doc(module_id: str, board: Board) -> dict[str, Any]:
    return {"module_id": module_id, "board": target_to_dict(board), "words": board_words(board),
            "in_view": in_view_words(board)}


@router.get("/modules/{module_id}/board", **role("read"))
def get_board(module_id: str, db: DbDep) -> dict[str, Any]:
    """The board the module's technicians use for the intrinsics, in words too."""
    return _board_doc(module_id, sessions.board_of(db, module_id))


@router.put("/modules/{module_id}/board", **role("technician"), responses={422: {}})
def put_board(module_id: str, db: DbDep, board: BoardBody) -> dict[str, Any]:
    """Set the module's board for the sessions started from now on (refused with the reason,
    and nothing changed, when it is not a valid board)."""
    return _board_doc(module_id, sessions.set_board(db, module_id=module_id, setting=board))
