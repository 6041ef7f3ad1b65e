"""Colour maps shared by the 3D scene and the plots, and the input checks of the viz layer.

The 3D view and the plotly figures colour errors the same way: Viridis (purple for small or
below-average values, yellow for large or above-average ones), as seed 000 Figs. 9-11 do for
the z error. `viridis(values, vmin, vmax)` gives (N, 3) uint8 RGB, `legend_ticks` the values
and colours a legend shows. The `check_*` helpers validate array shapes at the boundary of the
layer and raise InvalidInputError naming the expected shape.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError

# matplotlib's viridis sampled at 0, 1/8, ..., 1 (RGB 0-255); linear interpolation between
# these nine stops is within a few levels of the full 256-entry table.
_VIRIDIS = np.array(
    [
        [68, 1, 84],
        [71, 44, 122],
        [59, 81, 139],
        [44, 113, 142],
        [33, 144, 141],
        [39, 173, 129],
        [92, 200, 99],
        [170, 220, 50],
        [253, 231, 37],
    ],
    dtype=np.float64,
)

# The plotly name of the same map, so a figure's colour bar matches the 3D view.
PLOTLY_COLORSCALE = "Viridis"


def viridis(values: ArrayLike, vmin: float, vmax: float) -> NDArray[np.uint8]:
    """RGB colours (N, 3) uint8 of values (N,) on Viridis between vmin and vmax (clipped).

    vmin == vmax maps everything to the middle of the map.
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    span = float(vmax) - float(vmin)
    s = np.full(v.shape, 0.5) if span <= 0 else np.clip((v - vmin) / span, 0.0, 1.0)
    s = np.nan_to_num(s, nan=0.0)
    x = s * (len(_VIRIDIS) - 1)
    i = np.minimum(np.floor(x).astype(int), len(_VIRIDIS) - 2)
    f = (x - i)[:, None]
    rgb = _VIRIDIS[i] * (1.0 - f) + _VIRIDIS[i + 1] * f
    return np.round(rgb).astype(np.uint8)


def rgb_css(rgb: ArrayLike) -> str:
    """One colour (3,) 0-255 as a CSS string 'rgb(r,g,b)' (plotly's colour syntax)."""
    r, g, b = (int(c) for c in np.asarray(rgb).reshape(3))
    return f"rgb({r},{g},{b})"


def legend_ticks(vmin: float, vmax: float, n: int = 5) -> tuple[tuple[float, tuple[int, ...]], ...]:
    """n evenly spaced (value, (r, g, b)) pairs from vmin to vmax for a colour legend."""
    values = np.linspace(vmin, vmax, n)
    colours = viridis(values, vmin, vmax)
    return tuple(
        (float(v), tuple(int(c) for c in rgb)) for v, rgb in zip(values, colours, strict=True)
    )


def check_points(points: ArrayLike, dim: int, name: str, unit: str) -> NDArray[np.float64]:
    """points as a finite float (N, dim) array, or InvalidInputError naming the shape."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InvalidInputError(f"{name} must have shape (N, {dim}) {unit}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr


def check_vector(values: ArrayLike, n: int | None, name: str, unit: str) -> NDArray[np.float64]:
    """values as a float (n,) array (any length when n is None), or InvalidInputError."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        expected = "N" if n is None else str(n)
        raise InvalidInputError(f"{name} must have shape ({expected},) {unit}, got {arr.shape}")
    return arr


def check_image_size(image_size: ArrayLike) -> tuple[int, int]:
    """(width, height) in pixels as two positive ints, or InvalidInputError."""
    size = [int(s) for s in np.asarray(image_size).reshape(-1)]
    if len(size) != 2 or min(size) <= 0:
        raise InvalidInputError(f"image_size must be (width, height) pixels, got {image_size!r}")
    return size[0], size[1]
