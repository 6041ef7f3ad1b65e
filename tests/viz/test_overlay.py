"""The GenVisCalData overlay and the live detections: colours at the given points, the joining
lines, the served data, and the input checks."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.viz.overlay import (
    BLUE,
    GREEN,
    RED,
    draw_detections,
    draw_overlay,
    overlay_points,
)

MEASURED = np.array([[60.3, 50.0], [150.0, 120.6], [240.0, 60.0]])
BEFORE = MEASURED + [[25.0, 0.0], [-30.0, 0.0], [0.0, 40.0]]
AFTER = MEASURED + [[0.0, 20.0], [0.0, -18.0], [-22.0, 0.0]]


def _image():
    return np.full((200, 320, 3), 90, np.uint8)


def _at(img, p):
    return img[int(round(p[1])), int(round(p[0]))].tolist()


def test_each_point_has_its_colour():
    img = _image()
    out = draw_overlay(img, MEASURED, BEFORE, AFTER, radius_px=5)
    for m, b, a in zip(MEASURED, BEFORE, AFTER, strict=True):
        assert _at(out, m) == list(RED)
        assert _at(out, b) == list(BLUE)
        assert _at(out, a) == list(GREEN)
    np.testing.assert_array_equal(img, 90)  # the caller's image is untouched


def test_white_lines_join_each_pair():
    out = draw_overlay(_image(), MEASURED, BEFORE, AFTER, radius_px=3, labels=False)
    for m, p in [(MEASURED[0], BEFORE[0]), (MEASURED[2], BEFORE[2]), (MEASURED[1], AFTER[1])]:
        mid = out[int(round((m[1] + p[1]) / 2)), int(round((m[0] + p[0]) / 2))]
        assert mid.min() > 200  # white (anti-aliased), well above the grey background
    # Away from every point and line the image is the background.
    assert out[190, 10].tolist() == [90, 90, 90]


def test_errors_are_written_beside_each_pair():
    plain = draw_overlay(_image(), MEASURED, BEFORE, None, radius_px=4, labels=False)
    text = draw_overlay(_image(), MEASURED, BEFORE, None, radius_px=4)
    changed = np.any(plain != text, axis=2)
    group = np.array([MEASURED[0], BEFORE[0]])
    x0, y0 = int(group[:, 0].max()) + 4 + 3, int(group[:, 1].min()) - 4
    box = text[y0:y0 + 14, x0:x0 + 40]
    assert np.any(np.all(box == 30, axis=2))  # the dark label box ...
    assert np.any(box[..., 0] > 200)  # ... with blue-tinted digits on it
    assert changed.sum() < 0.1 * changed.size  # labels, not a smear over the image
    assert not np.any(np.all(text == GREEN, axis=2))  # no 'after' given: nothing green
    # A whole board's worth of points gets no labels unless asked for.
    many = np.column_stack([np.linspace(10, 300, 40), np.full(40, 100.0)])
    auto = draw_overlay(_image(), many, many + 3, None, radius_px=2)
    bare = draw_overlay(_image(), many, many + 3, None, radius_px=2, labels=False)
    np.testing.assert_array_equal(auto, bare)


def test_missing_points_are_left_out():
    measured = MEASURED.copy()
    measured[1] = np.nan
    out = draw_overlay(_image(), measured, None, AFTER, radius_px=4)
    assert _at(out, MEASURED[1]) == [90, 90, 90]
    assert _at(out, AFTER[1]) == list(GREEN)
    data = overlay_points(measured, None, AFTER)
    assert data["measured"][1] is None and data["error_after_px"][1] is None
    assert data["before"] is None and data["rms_before_px"] is None


def test_overlay_points_are_what_is_drawn():
    data = overlay_points(MEASURED, BEFORE, AFTER)
    np.testing.assert_allclose(data["measured"], MEASURED)
    np.testing.assert_allclose(data["before"], BEFORE)
    np.testing.assert_allclose(data["after"], AFTER)
    np.testing.assert_allclose(data["error_before_px"], [25.0, 30.0, 40.0])
    np.testing.assert_allclose(data["error_after_px"], [20.0, 18.0, 22.0])
    assert data["rms_after_px"] == pytest.approx(np.sqrt((20**2 + 18**2 + 22**2) / 3))
    assert data["colors"] == {"measured": "red", "before": "blue", "after": "green",
                              "pair": "white"}


def test_shapes_are_checked():
    with pytest.raises(InvalidInputError, match=r"\(3, 2\) pixels"):
        draw_overlay(_image(), MEASURED, BEFORE[:2], None)
    with pytest.raises(InvalidInputError, match=r"\(N, 2\) pixels"):
        overlay_points(np.zeros((3, 3)), None, None)
    with pytest.raises(InvalidInputError, match="uint8"):
        draw_overlay(np.zeros((10, 10, 4), np.uint8), MEASURED, None, None)


def test_detections_green_when_found_red_when_not():
    grey = np.full((200, 320), 90, np.uint8)
    found = draw_detections(grey, MEASURED, True, radius_px=4)
    assert found.shape == (200, 320, 3)
    for p in MEASURED:
        assert _at(found, p) == list(GREEN)
    mid = (MEASURED[0] + MEASURED[1]) / 2  # the polyline joins consecutive corners
    assert found[int(round(mid[1])), int(round(mid[0]))][1] > 150
    lost = draw_detections(grey, MEASURED, False, radius_px=4)
    for p in MEASURED:
        assert _at(lost, p) == list(RED)
    assert lost[int(round(mid[1])), int(round(mid[0]))].tolist() == [90, 90, 90]


def test_detections_line_breaks_where_the_board_skips_features():
    # a row of four corners 30 mm apart with the third missing, then the next row's first
    grey = np.full((200, 320), 90, np.uint8)
    px = np.array([[40.0, 50.0], [90.0, 50.0], [190.0, 50.0], [40.0, 120.0]])
    obj = np.array([[0.0, 0, 0], [0.03, 0, 0], [0.09, 0, 0], [0.0, 0.03, 0]])
    img = draw_detections(grey, px, True, radius_px=3, object_points=obj)
    assert img[50, 65][1] > 150  # neighbours joined
    assert img[50, 140].tolist() == [90, 90, 90]  # the gap where a corner was not seen
    assert img[85, 115].tolist() == [90, 90, 90]  # no line back to the next row
    joined = draw_detections(grey, px, True, radius_px=3)
    assert joined[50, 140][1] > 150  # without board points: joined in order, as before
