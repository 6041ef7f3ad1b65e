"""The checks of a step's captures, in a technician's words: enough views in which each camera
saw the whole board, and (for intrinsics) the board's corners spread over each image, so that
the lens distortion is seen near the edges and corners too (seed 000 §4.1: "covering the
entire field of view")."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from calbench.store.models import Capture
from calbench.workflow.procedures import StepSpec

GRID = (3, 3)
MIN_CELLS = 8


def coverage_cells(points: Sequence[Sequence[float]], image_size: Sequence[int]) -> np.ndarray:
    """Corner counts (rows, cols) over a GRID of the image from pixel points (N, 2)."""
    counts = np.zeros((GRID[1], GRID[0]), dtype=int)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not len(p):
        return counts
    w, h = float(image_size[0]), float(image_size[1])
    cx = np.clip((p[:, 0] / w * GRID[0]).astype(int), 0, GRID[0] - 1)
    cy = np.clip((p[:, 1] / h * GRID[1]).astype(int), 0, GRID[1] - 1)
    np.add.at(counts, (cy, cx), 1)
    return counts


_CELL_NAMES = (("top left", "top", "top right"), ("left", "centre", "right"),
               ("bottom left", "bottom", "bottom right"))


def check_views(captures: Sequence[Capture], spec: StepSpec) -> list[str]:
    """What the captures of a board step still lack (empty when it can be solved)."""
    problems = []
    for side in ("left", "right"):
        seen = [c for c in captures if c.meta.get("detections", {}).get(side, {}).get("found")]
        if len(seen) < spec.min_captures:
            problems.append(
                f"the {side} camera saw the whole board in {len(seen)} views, "
                f"{spec.min_captures} are needed; keep the whole board inside its image"
            )
        if spec.name != "intrinsics" or not seen:
            continue
        points: list[Any] = []
        for c in seen:
            points += c.meta["detections"][side]["points"]
        counts = coverage_cells(points, seen[0].meta["image_size"])
        empty = [_CELL_NAMES[r][k] for r in range(3) for k in range(3) if counts[r, k] == 0]
        if 9 - len(empty) < MIN_CELLS:
            problems.append(
                f"the board has not reached the {', '.join(empty)} of the {side} image: "
                "tilt and move it there"
            )
    return problems
