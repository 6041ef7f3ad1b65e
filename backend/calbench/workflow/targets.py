"""The boards a step uses, as the JSON a session stores: {"kind": "checkerboard", "cols": 9,
"rows": 6, "square": 0.08} or {"kind": "dotgrid", "cols": 17, "rows": 13, "square": 0.05,
"dot_radius": 0.008}; `board` names a module's default (seed 000 §4: the 9x6 checkerboard of
80 mm squares and the 17x13 grid of dots 50 mm apart)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from calbench.errors import InvalidInputError
from calbench.vision.targets import Checkerboard, DotGrid


def target_to_dict(target: Checkerboard | DotGrid) -> dict[str, Any]:
    """The stored form of a board."""
    if isinstance(target, DotGrid):
        return {"kind": "dotgrid", "cols": target.cols, "rows": target.rows,
                "square": target.pitch, "dot_radius": target.dot_radius}
    return {"kind": "checkerboard", "cols": target.cols, "rows": target.rows,
            "square": target.square}


def target_from_dict(d: Mapping[str, Any]) -> Checkerboard | DotGrid:
    """A board from its stored form; InvalidInputError naming what is wrong."""
    kind = d.get("kind")
    try:
        if kind == "checkerboard":
            return Checkerboard(int(d["cols"]), int(d["rows"]), float(d["square"]))
        if kind == "dotgrid":
            return DotGrid(int(d["cols"]), int(d["rows"]), float(d["square"]),
                           float(d.get("dot_radius", DotGrid().dot_radius)))
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInputError(f"board {dict(d)!r} is incomplete: {exc}") from exc
    raise InvalidInputError(f"unknown board kind {kind!r}; use checkerboard or dotgrid")


def default_target(kind: str) -> Checkerboard | DotGrid:
    """The seed's board of a kind ("checkerboard" or "dotgrid")."""
    return DotGrid() if kind == "dotgrid" else Checkerboard()
