"""Dot centroid offsets (vision/intrinsics/dot_bias.py) against rendered ink and the
closed-form conic."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render import Lighting, render_target
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import detect_dotgrid
from calbench.vision.intrinsics import (
    centroid_offsets,
    corrected_centroids,
    pinhole_centroid_offsets,
)
from calbench.vision.targets import CircularDotArray, DotGrid

STRONG = np.array([-0.35, 0.15, 0.001, -0.0005, -0.02])
# Large dots, close and steeply tilted: offsets of tenths of a pixel.
POSE = from_rotvec_t(np.array([-0.6, 0.45, 0.3]), np.array([0.02, -0.01, 0.42]))


def vga(dist=STRONG) -> CameraModel:
    return CameraModel(np.array([[700.0, 0, 330], [0, 700, 235], [0, 0, 1]]), dist, (640, 480))


def _ink_centroids(camera, target, T, radius) -> np.ndarray:
    """Intensity-weighted centroid (N, 2) px of each dot's ink in the noiseless render."""
    light = Lighting()
    grey = render_target(camera, target, T)[..., 0].astype(float)
    ink = (light.paper - grey) / (light.paper - light.ink)
    theta = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    out = []
    for centre in target.object_points():
        ring = centre + radius * np.column_stack([np.cos(theta), np.sin(theta), 0 * theta])
        x, y = project_points(camera, ring, T).T
        x0, y0, x1, y1 = int(x.min()) - 2, int(y.min()) - 2, int(x.max()) + 3, int(y.max()) + 3
        patch = ink[y0:y1, x0:x1]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        out.append([(patch * xx).sum() / patch.sum(), (patch * yy).sum() / patch.sum()])
    return np.array(out)


@pytest.mark.parametrize(
    "target",
    [DotGrid(7, 5, 0.04, 0.014), CircularDotArray((0.06, 0.12), (6, 12), dot_radius=0.012)],
    ids=["dotgrid", "circular"],
)
def test_offsets_move_projected_centres_onto_the_rendered_ink_centroids(target) -> None:
    camera = vga()
    centres = target.object_points()
    ink = _ink_centroids(camera, target, POSE, target.dot_radius)
    projected = project_points(camera, centres, POSE)
    offsets = centroid_offsets(camera, POSE, centres, target.dot_radius)
    # the bias is real here (up to a few tenths of a pixel) and the offsets account for it
    assert np.abs(ink - projected).max() > 0.1
    assert np.abs(ink - projected - offsets).max() < 0.01


def test_polygon_offsets_equal_the_pinhole_conic_centre() -> None:
    camera, target = vga(np.zeros(5)), DotGrid(9, 7, 0.04, 0.014)
    centres = target.object_points()
    exact = pinhole_centroid_offsets(camera.K, POSE, centres, target.dot_radius)
    assert np.abs(exact).max() > 0.1
    np.testing.assert_allclose(
        centroid_offsets(camera, POSE, centres, target.dot_radius), exact, atol=1e-6
    )
    # a circle seen face-on images to a circle about the projected centre
    frontal = from_rotvec_t(np.zeros(3), np.array([0.0, 0.0, 0.5]))
    assert np.abs(pinhole_centroid_offsets(camera.K, frontal, centres, 0.014)).max() < 1e-9


def test_corrected_detections_land_on_the_projected_centres() -> None:
    camera, target = vga(), DotGrid(7, 5, 0.04, 0.014)
    det = detect_dotgrid(render_target(camera, target, POSE), target)
    assert det.found and len(det.indices) == target.n_points
    centres = det.object_points(target)
    truth = project_points(camera, centres, POSE)
    fixed = corrected_centroids(camera, POSE, centres, det.points, target.dot_radius)
    raw_rms = np.sqrt(np.mean(np.sum((det.points - truth) ** 2, axis=1)))
    fixed_rms = np.sqrt(np.mean(np.sum((fixed - truth) ** 2, axis=1)))
    # the detector's own error on sharp renders is below a thousandth of a pixel
    assert raw_rms > 0.1 and fixed_rms < 0.005


def test_bad_shapes_are_refused_with_the_expected_shape() -> None:
    camera, centres = vga(), DotGrid(3, 3, 0.04).object_points()
    with pytest.raises(InvalidInputError, match=r"centres_g must be \(N, 3\)"):
        centroid_offsets(camera, POSE, centres[:, :2], 0.01)
    with pytest.raises(InvalidInputError, match=r"one row per dot centre \(N = 9\)"):
        corrected_centroids(camera, POSE, centres, np.zeros((8, 2)), 0.01)
    with pytest.raises(InvalidInputError, match="T_c_g must be a 4x4"):
        centroid_offsets(camera, np.eye(3), centres, 0.01)
