"""The predicted-vs-measured overlay of seed 001's GenVisCalData, and the live detections.

For every step that predicts image points (a fixture, a board's corners, a dot grid), the
overlay draws on the camera image: the measured position in red, the prediction with the
previous calibration in blue, with the updated calibration in green, a white line joining each
prediction to its measurement, and the pixel error of each prediction beside it. Images are
BGR uint8 (H, W, 3) as OpenCV gives them (grey (H, W) is accepted and drawn on in colour);
points are (N, 2) pixels (u right, v down) with (0, 0) the centre of the top-left pixel, which
is where OpenCV puts integer coordinates, so points are drawn at sub-pixel precision as they
are. A NaN row (a point not detected) is left out. `overlay_points` returns the same points and
errors as JSON-ready data, so the API can serve them and a browser test can check them.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError

# BGR, as the image is.
RED = (0, 0, 255)
BLUE = (255, 0, 0)
GREEN = (0, 255, 0)
WHITE = (255, 255, 255)
# Lighter tints for the numbers: pure blue text is unreadable on a dark label box.
_TEXT = {BLUE: (255, 170, 90), GREEN: (110, 255, 110)}
LABEL_MAX_POINTS = 30  # above this (a whole board) labels would cover the image
_SHIFT = 4  # fractional bits of cv2's sub-pixel drawing
_ONE = 1 << _SHIFT


def _as_bgr(image: ArrayLike) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise InvalidInputError(
            f"image must be uint8 (H, W) grey or (H, W, 3) BGR, got {img.dtype} {img.shape}"
        )
    # A copy in every case: the caller's image (often a stored capture) stays as it was.
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
    return np.asarray(out, dtype=np.uint8)


def _as_pixels(points: ArrayLike | None, n: int | None, name: str) -> NDArray[np.float64] | None:
    if points is None:
        return None
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or (n is not None and arr.shape[0] != n):
        rows = "N" if n is None else str(n)
        raise InvalidInputError(f"{name} must have shape ({rows}, 2) pixels, got {arr.shape}")
    return arr


def _fixed(p: NDArray[np.float64]) -> tuple[int, int]:
    return int(round(p[0] * _ONE)), int(round(p[1] * _ONE))


def default_radius(image_shape: tuple[int, ...]) -> int:
    """Marker radius in pixels for an image of this shape: readable on a tablet, small enough
    not to hide a neighbouring corner of a 9x6 board."""
    return max(3, round(min(image_shape[:2]) / 100))


def pair_errors(
    measured: NDArray[np.float64], predicted: NDArray[np.float64] | None
) -> NDArray[np.float64] | None:
    """|predicted - measured| (N,) in pixels; NaN where either is missing."""
    if predicted is None:
        return None
    return np.linalg.norm(predicted - measured, axis=1)


def _marker(img: NDArray[np.uint8], p: NDArray[np.float64], colour, radius: int) -> None:
    c = _fixed(p)
    cv2.circle(img, c, radius * _ONE, colour, 2, cv2.LINE_AA, _SHIFT)
    # A filled centre, so the exact point is visible (and checkable) inside the ring.
    cv2.circle(img, c, max(1, radius // 3) * _ONE, colour, -1, cv2.LINE_AA, _SHIFT)


def _label_block(
    img: NDArray[np.uint8], group: NDArray[np.float64],
    lines: list[tuple[str, tuple[int, int, int]]], radius: int,
) -> None:
    """Write lines (text, colour) stacked on a dark box to the right of a group of points."""
    scale = max(0.35, radius / 12)
    sizes = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0] for t, _ in lines]
    w = max(sw for sw, _ in sizes) + 4
    line_h = max(sh for _, sh in sizes) + 4
    h = line_h * len(lines)
    x = int(min(max(group[:, 0].max() + radius + 3, 0), img.shape[1] - w - 1))
    y = int(min(max(group[:, 1].min() - radius, 0), img.shape[0] - h - 1))
    # A dark box keeps the numbers legible on a bright board or sky.
    cv2.rectangle(img, (x, y), (x + w, y + h), (30, 30, 30), -1)
    for k, (text, colour) in enumerate(lines):
        base = (x + 2, y + (k + 1) * line_h - 3)
        cv2.putText(img, text, base, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def draw_overlay(
    image: ArrayLike,
    measured_px: ArrayLike,
    predicted_before_px: ArrayLike | None,
    predicted_after_px: ArrayLike | None,
    *,
    radius_px: int | None = None,
    labels: bool | None = None,
) -> NDArray[np.uint8]:
    """Draw the GenVisCalData overlay on a copy of image and return it (BGR uint8 (H, W, 3)).

    measured_px: (N, 2) pixels, drawn red; predicted_before_px: (N, 2) pixels predicted with
    the previous calibration, drawn blue, or None; predicted_after_px: (N, 2) with the updated
    calibration, drawn green, or None; radius_px: marker radius (default from the image size).
    White lines join each prediction to its measurement; each pair's error in pixels is
    written beside it in the prediction's colour (labels: None writes them for at most
    LABEL_MAX_POINTS points). Measured points are drawn last, on top.
    """
    img = _as_bgr(image)
    m = _as_pixels(measured_px, None, "measured_px")
    assert m is not None
    predictions = (
        (_as_pixels(predicted_before_px, len(m), "predicted_before_px"), BLUE),
        (_as_pixels(predicted_after_px, len(m), "predicted_after_px"), GREEN),
    )
    radius = default_radius(img.shape) if radius_px is None else int(radius_px)
    if radius < 1:
        raise InvalidInputError(f"radius_px must be at least 1 pixel, got {radius_px}")
    ok_m = np.all(np.isfinite(m), axis=1)
    for pred, _ in predictions:
        if pred is None:
            continue
        for a, b in zip(m, pred, strict=True):
            if np.all(np.isfinite(a)) and np.all(np.isfinite(b)):
                cv2.line(img, _fixed(a), _fixed(b), WHITE, 1, cv2.LINE_AA, _SHIFT)
    for pred, colour in predictions:
        if pred is not None:
            for b in pred[np.all(np.isfinite(pred), axis=1)]:
                _marker(img, b, colour, radius)
    for a in m[ok_m]:
        _marker(img, a, RED, radius)
    if labels is None:
        labels = len(m) <= LABEL_MAX_POINTS
    if labels:
        _write_errors(img, m, predictions, radius)
    return img


def _write_errors(
    img: NDArray[np.uint8],
    m: NDArray[np.float64],
    predictions: tuple[tuple[NDArray[np.float64] | None, tuple[int, int, int]], ...],
    radius: int,
) -> None:
    """One label block per measured point: the error of each of its predictions."""
    errors = [(pair_errors(m, pred), pred, colour) for pred, colour in predictions]
    for i in np.flatnonzero(np.all(np.isfinite(m), axis=1)):
        group, lines = [m[i]], []
        for err, pred, colour in errors:
            if err is not None and pred is not None and np.isfinite(err[i]):
                group.append(pred[i])
                lines.append((f"{err[i]:.1f}px", _TEXT[colour]))
        if lines:
            _label_block(img, np.array(group), lines, radius)


def _rows(points: NDArray[np.float64] | None) -> list[list[float] | None] | None:
    if points is None:
        return None
    return [[float(u), float(v)] if np.isfinite(u) and np.isfinite(v) else None
            for u, v in points]


def _rms(errors: NDArray[np.float64] | None) -> float | None:
    if errors is None or not np.any(np.isfinite(errors)):
        return None
    e = errors[np.isfinite(errors)]
    return float(np.sqrt(np.mean(e**2)))


def overlay_points(
    measured_px: ArrayLike,
    predicted_before_px: ArrayLike | None,
    predicted_after_px: ArrayLike | None,
) -> dict[str, Any]:
    """The overlay's points and errors as JSON-ready data (what draw_overlay draws).

    Inputs as for draw_overlay. Returns {"measured", "before", "after": lists of [u, v] pixels
    (None for a missing point; "before"/"after" None when not given), "error_before_px",
    "error_after_px": lists of floats (None where missing), "rms_before_px", "rms_after_px",
    "colors": {"measured": "red", "before": "blue", "after": "green", "pair": "white"}}.
    """
    m = _as_pixels(measured_px, None, "measured_px")
    assert m is not None
    before = _as_pixels(predicted_before_px, len(m), "predicted_before_px")
    after = _as_pixels(predicted_after_px, len(m), "predicted_after_px")
    out: dict[str, Any] = {"measured": _rows(m), "before": _rows(before), "after": _rows(after)}
    for key, pred in (("before", before), ("after", after)):
        errors = pair_errors(m, pred)
        out[f"error_{key}_px"] = (
            None if errors is None
            else [float(e) if np.isfinite(e) else None for e in errors]
        )
        out[f"rms_{key}_px"] = _rms(errors)
    out["colors"] = {"measured": "red", "before": "blue", "after": "green", "pair": "white"}
    return out


def draw_detections(
    image: ArrayLike, points_px: ArrayLike, found: bool, *, radius_px: int | None = None,
    object_points: ArrayLike | None = None,
) -> NDArray[np.uint8]:
    """The live view's detections on a copy of image (BGR uint8 (H, W, 3)).

    points_px: (N, 2) pixels in the detector's order (rows of the board); found: whether the
    whole target was detected. Found: green markers joined in order by a green polyline (the
    board is complete and its order is right); not found: red markers only (whatever partial
    detection there was), so a technician sees at a glance that this view cannot be captured.
    object_points (N, 3) m, the features' board points: the line is then broken where two
    consecutive features are not neighbours on the board (a row's end, or the corners a
    partial ChArUco view misses), so it never crosses what was not seen.
    """
    img = _as_bgr(image)
    pts = _as_pixels(points_px, None, "points_px")
    assert pts is not None
    keep = np.all(np.isfinite(pts), axis=1)
    pts = pts[keep]
    radius = default_radius(img.shape) if radius_px is None else int(radius_px)
    colour = GREEN if found else RED
    if found and len(pts) > 1:
        for run in _neighbour_runs(pts, None if object_points is None
                                   else np.asarray(object_points, np.float64)[keep]):
            fixed = np.array([_fixed(p) for p in run], dtype=np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [fixed], False, colour, 1, cv2.LINE_AA, _SHIFT)
    for p in pts:
        _marker(img, p, colour, radius)
    return img


def _neighbour_runs(pts: NDArray[np.float64], obj: NDArray[np.float64] | None
                    ) -> list[NDArray[np.float64]]:  # fmt: skip
    """pts split where consecutive board points are farther apart than 1.5 board pitches
    (the smallest step between consecutive ones); all of pts without board points."""
    if obj is None or len(obj) != len(pts):
        return [pts]
    step = np.linalg.norm(np.diff(obj, axis=0), axis=1)
    breaks = np.flatnonzero(step > 1.5 * np.min(step[step > 0], initial=np.inf)) + 1
    return [run for run in np.split(pts, breaks) if len(run) > 1]
