"""What every plotly figure of calbench shares: the template, the JSON conversion, the choice
of an exaggeration factor, and the reading of a 'rejected' argument."""

from __future__ import annotations

import base64
import json
from collections.abc import Collection, Sequence
from typing import Any

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError

TEMPLATE = "plotly_white"


def figure_dict(fig: go.Figure) -> dict[str, Any]:
    """A figure as plain JSON types: lists of numbers, None for NaN.

    plotly 6+ writes numpy arrays as base64 typed arrays ({"dtype", "bdata", "shape"});
    they are decoded here so the API's JSON, and the tests, read the numbers as they are.
    """
    return _plain(json.loads(pio.to_json(fig, validate=False, engine="json")))


def _nan_to_none(values: Any) -> Any:
    if isinstance(values, list):
        return [_nan_to_none(v) for v in values]
    return None if not np.isfinite(values) else values


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        if "bdata" in obj and "dtype" in obj:
            arr = np.frombuffer(base64.b64decode(obj["bdata"]), dtype=np.dtype(obj["dtype"]))
            if "shape" in obj:
                arr = arr.reshape([int(n) for n in str(obj["shape"]).split(",")])
            if arr.dtype.kind == "f":
                # NaN is not JSON: plotly.js reads null as a gap, as it does NaN.
                return _nan_to_none(arr.tolist())
            return arr.tolist()
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_plain(v) for v in obj]
    return obj


def nice_factor(ratio: float) -> float:
    """The largest of 1, 2, 5, 10, 20, 50, ... not above ratio (at least 1)."""
    if not np.isfinite(ratio) or not ratio > 1.0:
        return 1.0
    decade = 10.0 ** np.floor(np.log10(ratio))
    return float(max(m * decade for m in (1.0, 2.0, 5.0) if m * decade <= ratio))


def rejected_mask(rejected: Collection[Any] | ArrayLike, names: Sequence[str]) -> NDArray[np.bool_]:
    """rejected as (N,) bool: given as N bools, or as a collection of rejected view names."""
    items = rejected.tolist() if isinstance(rejected, np.ndarray) else list(rejected)  # type: ignore[arg-type]
    if items and all(isinstance(r, str) for r in items):
        unknown = set(items) - set(names)
        if unknown:
            raise InvalidInputError(f"rejected names unknown views {sorted(unknown)}")
        chosen = set(items)
        return np.array([n in chosen for n in names], dtype=bool)
    mask = np.asarray(items, dtype=bool).reshape(-1)
    if mask.shape != (len(names),):
        raise InvalidInputError(
            f"rejected must be ({len(names)},) bools or a set of view names, got {mask.shape}"
        )
    return mask
