"""The boards a step uses, as the JSON a session stores: {"kind": "checkerboard", "cols": 9,
"rows": 6, "square": 0.08}, {"kind": "dotgrid", "cols": 17, "rows": 13, "square": 0.05,
"dot_radius": 0.008}, {"kind": "charuco", "cols": 5, "rows": 7, "square": 0.04, "marker": 0.02,
"dictionary": "DICT_6X6_250"} or {"kind": "circles" | "acircles", "cols": 4, "rows": 11,
"square": 0.02, "dot_radius": null}, the fields of the command line's board options
(FORMATS.md); `board` names a module's default (seed 000 §4: the 9x6 checkerboard of 80 mm
squares and the 17x13 grid of dots 50 mm apart)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from calbench.errors import InvalidInputError
from calbench.vision.targets import Board, CharucoTarget, Checkerboard, CircleGrid, DotGrid

KINDS = ("checkerboard", "dotgrid", "charuco", "circles", "acircles")


def target_to_dict(target: Board) -> dict[str, Any]:
    """The stored form of a board."""
    if isinstance(target, DotGrid):
        return {"kind": "dotgrid", "cols": target.cols, "rows": target.rows,
                "square": target.pitch, "dot_radius": target.dot_radius}
    if isinstance(target, CharucoTarget):
        return {"kind": "charuco", "cols": target.cols, "rows": target.rows,
                "square": target.square, "marker": target.marker,
                "dictionary": target.dictionary}
    if isinstance(target, CircleGrid):
        return {"kind": "acircles" if target.asymmetric else "circles", "cols": target.cols,
                "rows": target.rows, "square": target.spacing, "dot_radius": target.dot_radius}
    return {"kind": "checkerboard", "cols": target.cols, "rows": target.rows,
            "square": target.square}


def target_from_dict(d: Mapping[str, Any]) -> Board:
    """A board from its stored form; InvalidInputError naming what is wrong."""
    kind = d.get("kind")
    try:
        if kind == "checkerboard":
            return Checkerboard(int(d["cols"]), int(d["rows"]), float(d["square"]))
        if kind == "dotgrid":
            return DotGrid(int(d["cols"]), int(d["rows"]), float(d["square"]),
                           float(d.get("dot_radius", DotGrid().dot_radius)))
        if kind == "charuco":
            return CharucoTarget(int(d["cols"]), int(d["rows"]), float(d["square"]),
                                 float(d["marker"]), str(d.get("dictionary", "DICT_6X6_250")))
        if kind in ("circles", "acircles"):
            radius = d.get("dot_radius")
            return CircleGrid(int(d["cols"]), int(d["rows"]), float(d["square"]),
                              kind == "acircles", None if radius is None else float(radius))
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInputError(f"board {dict(d)!r} is incomplete: {exc}") from exc
    raise InvalidInputError(f"unknown board kind {kind!r}; use one of {', '.join(KINDS)}")


def default_target(kind: str) -> Checkerboard | DotGrid:
    """The seed's board of a kind ("checkerboard" or "dotgrid")."""
    return DotGrid() if kind == "dotgrid" else Checkerboard()
