"""The checks of a step's captures, in a technician's words: enough views in which each camera
saw the board (whole, or for a ChArUco board enough of its corners), and (for intrinsics) the
board's corners spread over each image, so that the lens distortion is seen near the edges and
corners too (seed 000 §4.1: "covering the entire field of view"), and tilted every way with the
ball head ("multiple orientations"), so that the focal length is separated from the board's
distance."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from calbench.store.models import Capture
from calbench.vision.targets import Board
from calbench.viz.coverage import cell_counts, region_name, tilt_spread
from calbench.workflow.procedures import StepSpec
from calbench.workflow.targets import in_view_words

GRID = (3, 3)
MIN_CELLS = 8
MIN_TILT_DEG = 10.0
"""A view counts as tilted towards a side when its board leans that way by this much; the
lean is estimated at capture time with a guessed focal length, so the bar sits below the
15-40 deg a technician is asked for."""


def coverage_cells(points: Sequence[Sequence[float]], image_size: Sequence[int]) -> np.ndarray:
    """Corner counts (rows, cols) over a GRID of the image from pixel points (N, 2)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return cell_counts((int(image_size[0]), int(image_size[1])), p, GRID)


def _seen(captures: Sequence[Capture], side: str) -> list[Capture]:
    return [c for c in captures if c.meta.get("detections", {}).get(side, {}).get("found")]


def _coverage_problem(seen: Sequence[Capture], side: str) -> str | None:
    points: list[Any] = []
    for c in seen:
        points += c.meta["detections"][side]["points"]
    counts = coverage_cells(points, seen[0].meta["image_size"])
    empty = [region_name(k, r, GRID[0], GRID[1]) for r in range(GRID[1]) for k in range(GRID[0])
             if counts[r, k] == 0]
    if counts.size - len(empty) >= MIN_CELLS:
        return None
    return f"the board has not reached the {', '.join(empty)} of the {side} image: move it there"


def _tilt_problem(seen: Sequence[Capture], side: str) -> str | None:
    tilts = [c.meta["detections"][side]["tilt_deg"] for c in seen
             if c.meta["detections"][side].get("tilt_deg") is not None]
    if not tilts:
        return None
    spread = tilt_spread(np.array(tilts), min_tilt_deg=MIN_TILT_DEG)
    return None if not spread.missing else f"{side} camera: {spread.hint}"


def check_views(captures: Sequence[Capture], spec: StepSpec, board: Board) -> list[str]:
    """What the captures of a board step of `board` still lack (empty when it can be solved).
    A view counts for a camera when the board's detector found it there (`in_view_words`: a
    ChArUco board's partial view counts, every other board must be whole)."""
    problems = []
    need = in_view_words(board)
    for side in ("left", "right"):
        seen = _seen(captures, side)
        if len(seen) < spec.min_captures:
            problems.append(
                f"the {side} camera saw {need} in {len(seen)} views, "
                f"{spec.min_captures} are needed; keep {need} inside its image"
            )
        if spec.name != "intrinsics" or not seen:
            continue
        problems += [p for p in (_coverage_problem(seen, side), _tilt_problem(seen, side)) if p]
    return problems
