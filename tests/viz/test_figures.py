"""The plotly figures hold the numbers they were given: arrow end points, table cells, bars,
segments, thresholds, and the empty cells and tilt directions found on constructed cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t
from calbench.io.verification_format import polar_table_to_dict
from calbench.solve.verify import ErrorSummary, PolarErrorTable
from calbench.viz.figures import (
    accuracy_map,
    board_tilts_deg,
    coverage_map,
    drift_chart,
    nice_factor,
    reprojection_bars,
    residual_histogram,
    residual_vectors,
    tilt_spread,
    train_vs_heldout,
    verification_arrows,
    verification_table,
)


def _trace(fig, name):
    (trace,) = [t for t in fig["data"] if t.get("name", "").startswith(name)]
    return trace


def _polar_dots():
    r = np.repeat([300.0, 350.0], 5)
    a = np.radians(np.tile(np.linspace(230, 290, 5), 2))
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def test_arrows_run_from_the_scaled_measurement_to_the_target():
    rng = np.random.default_rng(0)
    target = _polar_dots()
    measured = target + rng.normal(0, 1.5, target.shape)
    z = np.linspace(-2.0, 2.0, len(target))
    fig = verification_arrows(target, measured, z, exaggeration=10)
    json.dumps(fig)  # JSON-ready as it is
    arrows = fig["layout"]["annotations"]
    assert len(arrows) == len(target)
    head = np.array([[a["x"], a["y"]] for a in arrows])
    tail = np.array([[a["ax"], a["ay"]] for a in arrows])
    np.testing.assert_allclose(head, target)
    np.testing.assert_allclose(tail, target + 10 * (measured - target))
    assert "x10" in fig["layout"]["title"]["text"]
    # Purple below the average depth, yellow above (z symmetric about its mean here).
    assert arrows[0]["arrowcolor"] == "rgb(68,1,84)"
    assert arrows[-1]["arrowcolor"] == "rgb(253,231,37)"
    np.testing.assert_allclose(_trace(fig, "target dots")["x"], target[:, 0])
    assert _trace(fig, "measured")["marker"]["colorscale"]  # the colour bar's scale is there


def test_arrow_exaggeration_is_chosen_and_stated():
    target = _polar_dots()
    measured = target + [1.0, 0.0]  # 1 mm errors; nearest dots 50 mm apart (the rings)
    fig = verification_arrows(target, measured, np.zeros(len(target)))
    k = fig["layout"]["meta"]["exaggeration"]
    assert k == 20.0  # 0.4 * 50 mm / 1 mm = 20
    assert f"x{k:g}" in fig["layout"]["title"]["text"]
    with pytest.raises(InvalidInputError, match="shape of target_xy_mm"):
        verification_arrows(target, measured[:3], np.zeros(len(target)))
    with pytest.raises(InvalidInputError, match=r"z_err_mm must have shape \(10,\)"):
        verification_arrows(target, measured, np.zeros(3))


def test_nice_factor():
    assert [nice_factor(x) for x in (0.3, 1.0, 1.9, 4.99, 7.0, 10.5, 260.0)] == [
        1.0, 1.0, 1.0, 2.0, 5.0, 10.0, 200.0]


def _table(mean, mx, rng):
    return PolarErrorTable(*(ErrorSummary(a, b, c) for a, b, c in zip(mean, mx, rng, strict=True)),
                           n=30)


def test_table_cells_are_the_seed_numbers():
    # Seed 000 Table 4, uncalibrated and calibrated.
    before = _table([4.92, 3.54, -0.76], [12.47, -5.5, 2.15], [20.5, 7.78, 3.05])
    after = _table([1.71, 1.35, 0.91], [2.56, 3.23, 2.06], [2.75, 2.2, 2.25])
    fig = verification_table(before, polar_table_to_dict(after))
    table = fig["data"][0]
    header, cols = table["header"]["values"], table["cells"]["values"]
    assert header == ["", "Average error (before)", "Average error (after)",
                      "Maximum error (before)", "Maximum error (after)",
                      "Error range (before)", "Error range (after)"]
    assert cols[0] == ["r (mm)", "θ (°)", "z (mm)"]
    assert cols[1] == [4.92, 3.54, -0.76] and cols[2] == [1.71, 1.35, 0.91]
    assert cols[3] == [12.47, -5.5, 2.15] and cols[6] == [2.75, 2.2, 2.25]
    single = verification_table(before)["data"][0]
    assert single["header"]["values"][1] == "Average error" and len(single["cells"]["values"]) == 4
    with pytest.raises(InvalidInputError, match="theta_deg"):
        verification_table({"r_mm": {}})


def test_reprojection_bars_mark_the_rejected_views():
    names = [f"view{i:02d}" for i in range(5)]
    rms = np.array([0.2, 0.3, 1.5, 0.25, 2.0])
    fig = reprojection_bars(rms, names, {"view02", "view04"}, threshold_px=1.0)
    used, rejected = _trace(fig, "used"), _trace(fig, "rejected")
    assert rejected["x"] == ["view02", "view04"]
    np.testing.assert_allclose(rejected["y"], [1.5, 2.0])
    assert used["x"] == ["view00", "view01", "view03"]
    expected = np.sqrt(np.mean(np.array([0.2, 0.3, 0.25]) ** 2))
    assert f"{expected:.3f} px" in fig["layout"]["title"]["text"]
    same = reprojection_bars(rms, names, [False, False, True, False, True])
    assert _trace(same, "rejected")["x"] == ["view02", "view04"]
    with pytest.raises(InvalidInputError, match="unknown views"):
        reprojection_bars(rms, names, {"view09"})


def test_histogram_holds_the_residuals():
    rng = np.random.default_rng(1)
    res = rng.normal(0, 0.3, (50, 2))
    fig = residual_histogram(res, "px")
    np.testing.assert_allclose(_trace(fig, "u")["x"], res[:, 0])
    np.testing.assert_allclose(_trace(fig, "v")["x"], res[:, 1])
    assert "N = 50" in fig["layout"]["title"]["text"]
    one = residual_histogram(np.array([1.0, np.nan, 3.0]), "mm")
    assert _trace(one, "residual")["x"] == [1.0, 3.0]
    with pytest.raises(InvalidInputError, match=r"\(N,\) or \(N, 2\)"):
        residual_histogram(np.zeros((4, 3)), "px")


def test_residual_vectors_start_at_the_points():
    pts = np.array([[10.0, 20.0], [600.0, 400.0]])
    res = np.array([[0.5, -0.2], [-1.0, 0.0]])
    fig = residual_vectors((640, 480), pts, res, scale=50)
    seg = _trace(fig, "residuals")
    xs, ys = seg["x"], seg["y"]
    np.testing.assert_allclose(xs[0::3], pts[:, 0])
    np.testing.assert_allclose(ys[1::3], pts[:, 1] + 50 * res[:, 1])
    assert xs[2::3] == [None, None]
    assert fig["layout"]["yaxis"]["range"] == [479.5, -0.5]  # v down, as in the image
    auto = residual_vectors((640, 480), pts, res)
    assert auto["layout"]["meta"]["scale"] == 20.0  # 0.05 * 640 / 1 px = 32 -> 20
    with pytest.raises(InvalidInputError, match="image_size"):
        residual_vectors((640,), pts, res)


def test_train_vs_heldout_bars():
    fig = train_vs_heldout(["c1", "c2", "c3"], [1.0, 2.0, np.nan], [np.nan, np.nan, 4.0])
    train, held = _trace(fig, "training"), _trace(fig, "held out")
    assert train["y"] == [1.0, 2.0, None] and held["y"] == [None, None, 4.0]
    assert "mean 1.50 mm" in train["name"] and "mean 4.00 mm" in held["name"]


def test_drift_chart_draws_the_threshold_and_flags_checks_above_it():
    dates = ["2026-12-01", "2026-12-02", "2026-12-03", "2026-12-04"]
    fig = drift_chart(dates, [0.5, 1.2, 2.6, 1.9], 2.0)
    threshold = _trace(fig, "threshold")
    assert threshold["y"] == [2.0, 2.0] and threshold["x"] == [dates[0], dates[-1]]
    assert fig["layout"]["meta"]["over_threshold"] == [2]
    colours = _trace(fig, "drift")["marker"]["color"]
    assert colours[2] != colours[3] == colours[0]
    with pytest.raises(InvalidInputError, match=r"drift must have shape \(4,\)"):
        drift_chart(dates, [1.0], 2.0)


def test_coverage_finds_the_empty_cell():
    # 600 x 400 image in 3 x 2 cells of 200 px: corners everywhere but the bottom right.
    views = [
        np.array([[-0.5, -0.5], [150.0, 100.0], [250.0, 50.0], [599.4, 10.0]]),
        np.array([[100.0, 300.0], [300.0, 399.0], [700.0, 350.0]]),  # the last is outside
    ]
    cov = coverage_map((600, 400), views, grid=(3, 2))
    np.testing.assert_array_equal(cov.counts, [[2, 1, 1], [1, 1, 0]])
    assert cov.empty_cells == ((2, 1),)
    assert "bottom right" in cov.hint
    (shape,) = cov.figure["layout"]["shapes"]
    assert (shape["x0"], shape["y0"]) == (399.5, 199.5)
    json.dumps(cov.to_dict())
    full = coverage_map((600, 400), views + [np.array([[500.0, 300.0]])], grid=(3, 2))
    assert full.empty_cells == () and "every part" in full.hint
    with pytest.raises(InvalidInputError, match=r"corners_px_list\[1\]"):
        coverage_map((600, 400), [views[0], np.zeros(4)])


def test_tilt_spread_names_the_missing_direction():
    tilts = np.array([[20.0, 0.0], [-25.0, 5.0], [0.0, 18.0], [5.0, -10.0]])
    spread = tilt_spread(tilts, min_tilt_deg=15)
    assert spread.missing == ("up",)
    assert "up" in spread.hint
    texts = [a["text"] for a in spread.figure["layout"]["annotations"]]
    assert texts == ["no view tilted up"]
    done = tilt_spread(np.vstack([tilts, [[0.0, -16.0]]]), min_tilt_deg=15)
    assert done.missing == () and done.figure["layout"].get("annotations", []) == []


def test_board_tilts_from_poses():
    square = from_rotvec_t([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    turned = from_rotvec_t([0.0, np.radians(20), 0.0], [0.0, 0.0, 1.0])
    flipped = from_rotvec_t([np.pi, 0.0, 0.0], [0.0, 0.0, 1.0]) @ from_rotvec_t(
        [np.radians(-30), 0.0, 0.0], [0.0, 0.0, 0.0])
    tilts = board_tilts_deg(np.stack([square, turned, flipped]))
    np.testing.assert_allclose(tilts[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.abs(tilts[1]), [20.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(tilts[2]), [0.0, 30.0], atol=1e-9)


def test_accuracy_map_holds_the_slices_and_draws_the_dots_on_the_nearest():
    x, y, z = np.array([-10.0, 0.0, 10.0, 20.0]), np.array([0.0, 10.0]), np.array([-100.0, 0.0])
    std = np.arange(16, dtype=float).reshape(2, 2, 4) / 10
    std[0, 0, 0] = np.nan  # masked
    target = np.array([[0.0, 0.0, -96.0], [10.0, 10.0, 4.0], [20.0, 0.0, 3.0]])
    measured = target + [[0.3, 0.4, 0.0], [0.0, 0.0, 0.1], [0.0, 0.2, 0.0]]
    fig = accuracy_map(x, y, z, std.tolist(), slice_labels=["700 mm", "800 mm"],
                       target_mm=target, measured_mm=measured, dot_std_mm=[0.1, 0.2, 0.3])
    heat = [t for t in fig["data"] if t["type"] == "heatmap"]
    dots = [t for t in fig["data"] if t["type"] == "scatter"]
    assert heat[0]["z"][0][0] is None and heat[1]["z"] == std[1].tolist()
    assert [len(d["x"]) for d in dots] == [1, 2]  # by z: -96 on the first, 4 and 3 on the second
    np.testing.assert_allclose(dots[1]["marker"]["color"], [0.1, 0.2])
    scale = fig["layout"]["coloraxis"]
    assert scale["cmax"] == 1.5 and "mm" in scale["colorbar"]["title"]["text"]
    summary = fig["layout"]["meta"]["summary"]
    assert summary.startswith("Predicted 0.10-1.50 mm (1 std, 3D)")
    assert "x = +20, y = +10 mm (800 mm)" in summary
    assert "measured 0.32 mm RMS" in summary and "predicted 0.22 mm" in summary
    with pytest.raises(InvalidInputError, match=r"std_mm must have shape \(H, ny, nx\)"):
        accuracy_map(x, y, z, std[:1])
    with pytest.raises(InvalidInputError, match="measured_mm"):
        accuracy_map(x, y, z, std, target_mm=target, measured_mm=measured[:2])
