"""The checks of a board step's captures name what is missing: too few views, an image area
the board never reached, a side the board was never tilted towards."""

from __future__ import annotations

import numpy as np

from calbench.store.models import Capture
from calbench.vision.targets import CharucoTarget, Checkerboard
from calbench.workflow.checks import check_views
from calbench.workflow.procedures import FULL

SIZE = [640, 400]


def _capture(points: np.ndarray, tilt: tuple[float, float], found: bool = True) -> Capture:
    side = {"found": found, "n": len(points), "points": points.tolist(), "tilt_deg": list(tilt)}
    return Capture(session_id=1, step_name="intrinsics", seq=1, images={"left": "a", "right": "b"},
                   meta={"detections": {"left": side, "right": side}, "image_size": SIZE})


def _grid(cx: float, cy: float) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(cx - 60, cx + 60, 9), np.linspace(cy - 40, cy + 40, 6))
    return np.column_stack([u.ravel(), v.ravel()])


CENTRES = [(100, 70), (320, 70), (540, 70), (100, 200), (320, 200), (540, 200), (100, 330),
           (320, 330), (540, 330)]
TILTS = [(20, 0), (-20, 0), (0, 20), (0, -20)]


def test_enough_views_covering_the_image_and_tilted_every_way_pass() -> None:
    caps = [_capture(_grid(*CENTRES[k % 9]), TILTS[k % 4]) for k in range(15)]
    assert check_views(caps, FULL.step("intrinsics"), Checkerboard()) == []


def test_too_few_views_are_counted_per_camera() -> None:
    caps = [_capture(_grid(*CENTRES[k % 9]), TILTS[k % 4]) for k in range(5)]
    problems = check_views(caps, FULL.step("intrinsics"), Checkerboard())
    assert any("left camera saw the whole board in 5 views, 15 are needed" in p for p in problems)


def test_a_charuco_boards_partial_views_count_and_the_message_says_so() -> None:
    caps = [_capture(_grid(*CENTRES[k % 9])[:12], TILTS[k % 4]) for k in range(5)]
    problems = check_views(caps, FULL.step("intrinsics"), CharucoTarget())
    assert any("left camera saw at least 6 of the board's corners, not all on one line in 5 "
               "views" in p for p in problems), problems


def test_an_unreached_corner_of_the_image_is_named() -> None:
    caps = [_capture(_grid(*CENTRES[k % 6]), TILTS[k % 4]) for k in range(16)]
    problems = check_views(caps, FULL.step("intrinsics"), Checkerboard())
    assert any("bottom left, bottom, bottom right of the left image" in p for p in problems)


def test_a_side_never_tilted_towards_is_named() -> None:
    caps = [_capture(_grid(*CENTRES[k % 9]), TILTS[k % 3]) for k in range(15)]
    problems = check_views(caps, FULL.step("intrinsics"), Checkerboard())
    assert any("towards the up" in p for p in problems), problems


def test_redoing_a_step_makes_everything_that_used_it_stale() -> None:
    assert FULL.dependents("intrinsics") == ("stereo", "camera-to-world")
    assert FULL.dependents("kinematic") == ("integration", "verification")
    assert FULL.dependents("verification") == ()
