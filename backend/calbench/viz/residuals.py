"""Plotly figures of a solve's residuals: per-view bars, histograms, vectors over the image.

Pixels are (u right, v down) with (0, 0) the centre of the top-left pixel, so the image area
runs from -0.5 to width - 0.5 and the vertical axis is drawn downwards as in the image.
Figures are JSON-ready dicts (see viz.figures).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any

import numpy as np
import plotly.graph_objects as go
from numpy.typing import ArrayLike

from calbench.errors import InvalidInputError
from calbench.viz._plot import TEMPLATE, figure_dict, nice_factor, rejected_mask
from calbench.viz.colors import PLOTLY_COLORSCALE, check_image_size, check_points, check_vector


def reprojection_bars(
    per_view_rms_px: ArrayLike,
    names: Sequence[str],
    rejected: Collection[Any] | ArrayLike = (),
    *,
    threshold_px: float | None = None,
) -> dict[str, Any]:
    """Per-view reprojection RMS as bars, the rejected views marked.

    per_view_rms_px: (N,) pixels; names: N view names (x axis, in this order); rejected: (N,)
    bools or the names of the views the solver left out, drawn as hatched red bars in their
    own trace "rejected"; threshold_px: the rejection threshold, drawn as a dashed line. The
    title gives the RMS over the views that were used.
    """
    names = [str(n) for n in names]
    rms = check_vector(per_view_rms_px, len(names), "per_view_rms_px", "pixels")
    mask = rejected_mask(rejected, names)
    fig = go.Figure()
    for keep, label, marker in (
        (~mask, "used", {"color": "#4c78a8"}),
        (mask, "rejected", {"color": "#d62728", "pattern": {"shape": "/"}}),
    ):
        fig.add_trace(go.Bar(
            x=[n for n, k in zip(names, keep, strict=True) if k], y=rms[keep],
            name=label, marker=marker,
        ))
    used = rms[~mask]
    overall = float(np.sqrt(np.mean(used**2))) if len(used) else float("nan")
    if threshold_px is not None:
        fig.add_hline(y=float(threshold_px), line={"color": "#d62728", "dash": "dash"},
                      annotation_text=f"threshold {threshold_px:g} px")
    fig.update_layout(
        template=TEMPLATE, barmode="overlay",
        title={"text": f"Reprojection error per view (RMS of used views {overall:.3f} px)"},
        xaxis={"title": {"text": "view"}, "type": "category", "categoryorder": "array",
               "categoryarray": names},
        yaxis={"title": {"text": "RMS (px)"}, "rangemode": "tozero"},
    )
    return figure_dict(fig)


def residual_histogram(
    residuals: ArrayLike, unit: str, *, nbins: int | None = None, title: str = "Residuals"
) -> dict[str, Any]:
    """A histogram of residuals in `unit`.

    residuals: (N,) values, or (N, 2) pixel residuals (u, v), drawn as two overlaid
    histograms "u" and "v"; NaN entries are left out. The title gives N and the RMS.
    """
    r = np.asarray(residuals, dtype=np.float64)
    if r.ndim == 1:
        columns = [("residual", r)]
    elif r.ndim == 2 and r.shape[1] == 2:
        columns = [("u", r[:, 0]), ("v", r[:, 1])]
    else:
        raise InvalidInputError(f"residuals must have shape (N,) or (N, 2) {unit}, got {r.shape}")
    fig = go.Figure()
    for label, values in columns:
        values = values[np.isfinite(values)]
        fig.add_trace(go.Histogram(x=values, name=label, nbinsx=nbins, opacity=0.7))
    finite = r[np.isfinite(r)]
    rms = float(np.sqrt(np.mean(finite**2))) if finite.size else float("nan")
    fig.update_layout(
        template=TEMPLATE, barmode="overlay",
        title={"text": f"{title} (N = {len(r)}, RMS {rms:.3g} {unit})"},
        xaxis={"title": {"text": f"residual ({unit})"}}, yaxis={"title": {"text": "count"}},
    )
    return figure_dict(fig)


def residual_vectors(
    image_size: ArrayLike,
    points_px: ArrayLike,
    residuals_px: ArrayLike,
    scale: float | None = None,
) -> dict[str, Any]:
    """Reprojection residual vectors drawn over the image area.

    image_size: (width, height) pixels; points_px: (N, 2) measured points; residuals_px:
    (N, 2) measured - predicted, pixels; scale: drawn length over true length (None: 1, 2,
    5, 10, ... so the longest vector is ~5 % of the image width; the title states it). Trace
    "residuals" holds the segments (x, y: point, point + scale * residual, None, ...); trace
    "points" the points, coloured by the residual's size (colour bar in px).
    """
    width, height = check_image_size(image_size)
    pts = check_points(points_px, 2, "points_px", "pixels")
    res = check_points(residuals_px, 2, "residuals_px", "pixels")
    if res.shape != pts.shape:
        raise InvalidInputError(
            f"residuals_px must have the shape of points_px {pts.shape}, got {res.shape}"
        )
    size = np.linalg.norm(res, axis=1)
    if scale is None:
        largest = float(size.max(initial=0.0))
        scale = nice_factor(0.05 * width / largest) if largest > 0 else 1.0
    if not scale > 0:
        raise InvalidInputError(f"scale must be positive, got {scale}")
    ends = pts + scale * res
    nan = np.full(len(pts), np.nan)
    xs = np.column_stack([pts[:, 0], ends[:, 0], nan]).ravel()
    ys = np.column_stack([pts[:, 1], ends[:, 1], nan]).ravel()
    fig = go.Figure([
        go.Scatter(x=xs, y=ys, mode="lines", name="residuals",
                   line={"color": "#d62728", "width": 1.5}, hoverinfo="skip"),
        go.Scatter(
            x=pts[:, 0], y=pts[:, 1], mode="markers", name="points",
            marker={"size": 4, "color": size, "colorscale": PLOTLY_COLORSCALE,
                    "colorbar": {"title": {"text": "px"}}},
            customdata=np.column_stack([res, size]),
            hovertemplate="(%{x:.1f}, %{y:.1f}) px<br>residual (%{customdata[0]:.2f}, "
            "%{customdata[1]:.2f}) = %{customdata[2]:.2f} px<extra></extra>",
        ),
    ])
    fig.add_shape(type="rect", x0=-0.5, y0=-0.5, x1=width - 0.5, y1=height - 0.5,
                  line={"color": "#444444"})
    fig.update_layout(
        template=TEMPLATE, showlegend=False,
        title={"text": f"Reprojection residuals (vectors x{scale:g})"},
        xaxis={"title": {"text": "u (px)"}, "range": [-0.5, width - 0.5], "constrain": "domain"},
        yaxis={"title": {"text": "v (px)"}, "range": [height - 0.5, -0.5],
               "scaleanchor": "x", "scaleratio": 1},
        meta={"scale": scale},
    )
    return figure_dict(fig)
