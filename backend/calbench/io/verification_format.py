"""Verification results as JSON-ready documents (`solve.verify`), and the polar error table
read back from one.

An error row (`ErrorSummary`): {"mean", "max", "range"} in display units (mm, deg), null where
no dot gave a value (theta of the centre dot alone). The polar table (`PolarErrorTable`) is
FORMATS.md's `verification.hand_eye` shape: {"r_mm", "theta_deg", "z_mm"} rows. A report
(`VerificationReport`) adds "euclidean_mm" {"mean", "max", "rms"}, "accuracy_percent" (seed
002 Eq. 11-12), "n" (dots) and "per_height" [{"height_m", "r_mm", "theta_deg", "z_mm"}]; a
before/after pair (`BeforeAfter`) is {"before", "after", "euclidean_rms_ratio"} (after over
before).

The accuracy map (`solve.accuracy_map.AccuracyMap`), the verification step's "accuracy_map":
{"x_mm" (nx,), "y_mm" (ny,), "heights_w_mm" (H,) the slices' world z, "plate_heights_mm" (H,)
the plate's heights above the base they stand for, "std_mm" (H, ny, nx) the predicted 3D std
of reaching a fruit the cameras see and "std_commanded_mm" that of driving to a known world
point (point_base_std's terms), null where masked, and "dots": {"std_mm", "std_commanded_mm"}
(N,) the same at the verification's dots}.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from calbench.errors import InvalidInputError
from calbench.io.checks import check_finite, check_positive
from calbench.solve.accuracy_map import AccuracyMap, PositioningAccuracy
from calbench.solve.verify import BeforeAfter, ErrorSummary, PolarErrorTable, VerificationReport

_ROWS = ("r_mm", "theta_deg", "z_mm")
_STATS = ("mean", "max", "range")


def _number(x: float) -> float | None:
    """JSON has no NaN: an undefined statistic is null."""
    return None if not np.isfinite(x) else float(x)


def error_summary_to_dict(summary: ErrorSummary) -> dict[str, float | None]:
    """{"mean", "max", "range"} of one error row; null for NaN."""
    return {k: _number(getattr(summary, k)) for k in _STATS}


def polar_table_to_dict(table: PolarErrorTable) -> dict[str, dict[str, float | None]]:
    """FORMATS.md's `verification.hand_eye` shape: the r_mm, theta_deg and z_mm rows."""
    return {row: error_summary_to_dict(getattr(table, row)) for row in _ROWS}


def verification_to_dict(report: VerificationReport) -> dict[str, Any]:
    """The table of all dots plus Euclidean, accuracy, count and per-height keys."""
    out: dict[str, Any] = polar_table_to_dict(report.table)
    e = report.euclidean * 1e3
    out["euclidean_mm"] = {"mean": float(e.mean()), "max": float(e.max()),
                           "rms": float(np.sqrt(np.mean(e**2)))}
    out["accuracy_percent"] = float(report.accuracy_percent)
    out["n"] = report.table.n
    out["per_height"] = [{"height_m": h, **polar_table_to_dict(t)} for h, t in report.per_height]
    return out


def before_after_to_dict(pair: BeforeAfter) -> dict[str, Any]:
    """Both reports and the ratio of their Euclidean RMS (after / before)."""
    rms_before = np.sqrt(np.mean(pair.before.euclidean**2))
    return {
        "before": verification_to_dict(pair.before),
        "after": verification_to_dict(pair.after),
        "euclidean_rms_ratio": float(
            np.sqrt(np.mean(pair.after.euclidean**2)) / max(rms_before, 1e-300)
        ),
    }


def _statistic(row: Mapping[str, Any], key: str, where: str) -> float:
    value = row.get(key)
    if value is None:
        return float("nan")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidInputError(f"{where}.{key} must be a number or null, got {value!r}")
    # an error statistic is a size: NaN travels as null, a mean may be signed, a range not
    return check_positive(value, f"{where}.{key}", zero=True) if key == "range" else (
        check_finite(value, f"{where}.{key}"))


def polar_table_from_dict(d: Any, *, n: int = 0) -> PolarErrorTable:
    """The polar table of a `verification.hand_eye` object (e.g. from a published calibration;
    null statistics become NaN); n: the dot count, which the object does not carry (its "n"
    when present). InvalidInputError naming the row for a missing row or a non-number."""
    if not isinstance(d, Mapping):
        raise InvalidInputError("a verification table must be a JSON object")
    rows = []
    for row in _ROWS:
        if not isinstance(d.get(row), Mapping):
            raise InvalidInputError(f"verification table has no {row!r} row")
        rows.append(ErrorSummary(*(_statistic(d[row], k, row) for k in _STATS)))
    count = d.get("n", n)
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise InvalidInputError(f"verification table: 'n' must be a count, got {count!r}")
    return PolarErrorTable(*rows, n=count)


def _mm(values: Any) -> Any:
    return [_mm(v) for v in values] if np.ndim(values) else _number(1e3 * float(values))


def accuracy_map_to_dict(m: AccuracyMap, dots: PositioningAccuracy,
                         plate_heights_m: Any) -> dict[str, Any]:
    """The map's document (module docstring), millimetres; masked points null."""
    shape = m.std.shape
    return {"x_mm": _mm(m.x_w), "y_mm": _mm(m.y_w), "heights_w_mm": _mm(m.heights_w),
            "plate_heights_mm": _mm(np.asarray(plate_heights_m, dtype=np.float64)),
            "std_mm": _mm(m.std), "std_commanded_mm": _mm(m.accuracy.std_commanded.reshape(shape)),
            "dots": {"std_mm": _mm(dots.std), "std_commanded_mm": _mm(dots.std_commanded)}}
