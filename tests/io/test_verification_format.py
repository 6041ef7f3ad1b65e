"""The verification documents: FORMATS.md's table shape, null for NaN, and the table read back."""

from __future__ import annotations

import json
import math

import pytest

from calbench.errors import InvalidInputError
from calbench.io.verification_format import polar_table_from_dict, polar_table_to_dict
from calbench.solve.verify import ErrorSummary, PolarErrorTable

TABLE = PolarErrorTable(
    ErrorSummary(0.7, 3.15, 5.65), ErrorSummary(float("nan"), float("nan"), float("nan")),
    ErrorSummary(-1.0, -2.0, 1.5), n=12,
)  # fmt: skip


def test_the_table_round_trips_through_json_with_null_for_nan() -> None:
    doc = json.loads(json.dumps(polar_table_to_dict(TABLE), allow_nan=False))
    assert doc["r_mm"] == {"mean": 0.7, "max": 3.15, "range": 5.65}
    assert doc["theta_deg"] == {"mean": None, "max": None, "range": None}
    back = polar_table_from_dict(doc, n=12)
    assert back.r_mm == TABLE.r_mm and back.z_mm == TABLE.z_mm and back.n == 12
    assert math.isnan(back.theta_deg.mean)


def test_a_table_without_a_row_or_with_a_string_is_refused() -> None:
    doc = polar_table_to_dict(TABLE)
    with pytest.raises(InvalidInputError, match="no 'z_mm' row"):
        polar_table_from_dict({k: v for k, v in doc.items() if k != "z_mm"})
    with pytest.raises(InvalidInputError, match="r_mm.max must be a number"):
        polar_table_from_dict({**doc, "r_mm": {**doc["r_mm"], "max": "3"}})
