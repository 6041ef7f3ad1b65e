"""The renderer draws targets where `project_points` says they are (hardware/sim/render.py)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render import Lighting, render_stereo_pair, render_target
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.targets import Checkerboard, CircularDotArray, DotGrid

STRONG = np.array([-0.35, 0.15, 0.001, -0.0005, -0.02])


def vga(dist=STRONG) -> CameraModel:
    return CameraModel(np.array([[700.0, 0, 330], [0, 700, 235], [0, 0, 1]]), dist, (640, 480))


POSES = [
    from_rotvec_t(np.array([0.1, 0.2, 0.05]), np.array([0.03, -0.01, 0.7])),
    from_rotvec_t(np.array([-0.3, 0.25, 0.4]), np.array([0.03, -0.01, 0.7])),
    from_rotvec_t(np.array([0.5, -0.1, 1.2]), np.array([0.03, -0.01, 0.7])),
]


def _nearest_error(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.linalg.norm(found[:, None] - truth[None], axis=2).min(axis=1)


@pytest.mark.parametrize("dist", [np.zeros(5), STRONG], ids=["pinhole", "strong-barrel"])
@pytest.mark.parametrize("pose", range(len(POSES)))
def test_detected_chessboard_corners_agree_with_project_points(dist, pose) -> None:
    camera, board = vga(dist), Checkerboard(9, 6, 0.04)
    grey = render_target(camera, board, POSES[pose])[..., 0]
    found, corners = cv2.findChessboardCornersSB(grey, (9, 6), flags=cv2.CALIB_CB_ACCURACY)
    assert found
    err = _nearest_error(
        corners.reshape(-1, 2), project_points(camera, board.object_points(), POSES[pose])
    )
    # The detector's own bias on sharp synthetic boards is ~0.02 px rms; the rendering is exact
    # (see the brute-force test below).
    assert np.sqrt(np.mean(err**2)) < 0.05
    assert err.max() < 0.1


def _brute_force_levels(camera, target, T, n=16) -> np.ndarray:
    """Point-sampled reference: n x n samples per pixel undistorted by OpenCV, labelled by hand."""
    w, h = camera.image_size
    offs = (np.arange(n) + 0.5) / n - 0.5
    u, v = np.meshgrid(
        np.arange(w * n) // n + np.tile(offs, w), np.arange(h * n) // n + np.tile(offs, h)
    )
    rays = cv2.undistortPoints(
        np.stack([u, v], -1).reshape(-1, 1, 2),
        camera.K,
        camera.dist,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-14),
    )
    H = np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
    X, Y = (
        cv2.perspectiveTransform(rays, np.linalg.inv(H)).reshape(h * n, w * n, 2).transpose(2, 0, 1)
    )
    if isinstance(target, Checkerboard):
        i = np.floor(X / target.square + (target.cols + 1) / 2)
        j = np.floor(Y / target.square + (target.rows + 1) / 2)
        paper = (i >= -1) & (i <= target.cols + 1) & (j >= -1) & (j <= target.rows + 1)
        ink = (i >= 0) & (i <= target.cols) & (j >= 0) & (j <= target.rows) & ((i + j) % 2 == 0)
    else:
        paper = (np.abs(X) < target.extent[0] / 2) & (np.abs(Y) < target.extent[1] / 2)
        i = np.clip(np.rint(X / target.pitch + (target.cols - 1) / 2), 0, target.cols - 1)
        j = np.clip(np.rint(Y / target.pitch + (target.rows - 1) / 2), 0, target.rows - 1)
        cx = (i - (target.cols - 1) / 2) * target.pitch
        cy = (j - (target.rows - 1) / 2) * target.pitch
        ink = (X - cx) ** 2 + (Y - cy) ** 2 < target.dot_radius**2
    light = Lighting()
    levels = np.where(paper, light.paper, light.background) - np.where(
        ink, light.paper - light.ink, 0
    )
    return levels.reshape(h, n, w, n).mean(axis=(1, 3))


@pytest.mark.parametrize(
    "target, distance",
    [
        (Checkerboard(5, 4, 0.05), 0.6),
        (DotGrid(5, 4, 0.05, 0.015), 0.6),
        (DotGrid(5, 4, 0.05, 0.015), 0.12),
    ],
    ids=["checker", "dots", "dots-close-up"],
)
def test_grey_levels_equal_the_exact_pixel_coverage(target, distance) -> None:
    # Close up, a texel of the dot label texture (1 / 16 dot radius) spans over a pixel.
    camera = CameraModel(np.array([[180.0, 0, 81], [0, 180, 59], [0, 0, 1]]), STRONG, (160, 120))
    T = from_rotvec_t(np.array([0.35, -0.3, 0.3]), np.array([0.01, 0.02, distance]))
    rendered = render_target(camera, target, T)[..., 0].astype(float)
    reference = _brute_force_levels(camera, target, T)
    diff = np.abs(rendered - reference)
    contrast = Lighting().paper - Lighting().ink
    # 16 x 16 regular point samples resolve coverage to 1/256 of the contrast (0.8 grey
    # levels) per sample row an edge crosses, up to ~4 levels on a curved edge (32 x 32
    # samples agree with the rendering to 1 level); a missed edge pixel is off by tens.
    assert diff.mean() < 0.1
    assert diff.max() < 0.025 * contrast


@pytest.mark.parametrize(
    "target",
    [
        DotGrid(9, 7, 0.05, 0.01),
        DotGrid(8, 6, 0.05, 0.012),
        CircularDotArray((0.08, 0.16), (8, 16), dot_radius=0.008),
    ],
    ids=["dotgrid-odd", "dotgrid-even", "circular"],
)
def test_dot_ink_centroids_equal_the_projected_circles_centroids(target) -> None:
    camera, T = vga(), from_rotvec_t(np.array([-0.5, 0.3, 0.4]), np.array([0.03, -0.01, 0.75]))
    light = Lighting()
    ink = (light.paper - render_target(camera, target, T)[..., 0].astype(float)) / (
        light.paper - light.ink
    )
    theta = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    for centre in target.object_points():
        circle = centre + target.dot_radius * np.column_stack(
            [np.cos(theta), np.sin(theta), 0 * theta]
        )
        x, y = project_points(camera, circle, T).T
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        area = cross.sum() / 2
        truth = np.array(
            [((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]
        ) / (6 * area)
        x0, y0 = int(x.min()) - 2, int(y.min()) - 2
        x1, y1 = int(x.max()) + 3, int(y.max()) + 3
        patch = ink[y0:y1, x0:x1]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        centroid = np.array([(patch * xx).sum(), (patch * yy).sum()]) / patch.sum()
        assert np.linalg.norm(centroid - truth) < 0.01
        assert patch.sum() == pytest.approx(abs(area), rel=1e-3)


def test_noise_is_seeded_and_has_the_requested_std() -> None:
    camera, board = vga(), Checkerboard(9, 6, 0.04)
    clean = render_target(camera, board, POSES[0]).astype(float)
    a = render_target(camera, board, POSES[0], noise_std=3.0, rng=np.random.default_rng(7))
    b = render_target(camera, board, POSES[0], noise_std=3.0, rng=np.random.default_rng(7))
    c = render_target(camera, board, POSES[0], noise_std=3.0, rng=np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a.astype(float) - clean) == pytest.approx(3.0, rel=0.05)


def test_blur_keeps_the_corners_in_place() -> None:
    camera, board = vga(), Checkerboard(9, 6, 0.04)
    grey = render_target(camera, board, POSES[1], blur_sigma_px=1.5)[..., 0]
    found, corners = cv2.findChessboardCornersSB(grey, (9, 6), flags=cv2.CALIB_CB_ACCURACY)
    assert found
    err = _nearest_error(
        corners.reshape(-1, 2), project_points(camera, board.object_points(), POSES[1])
    )
    assert np.sqrt(np.mean(err**2)) < 0.05


def test_vignetting_darkens_the_image_corners_by_the_given_fraction() -> None:
    camera = CameraModel(
        np.array([[200.0, 0, 80], [0, 200, 60], [0, 0, 1]]), np.zeros(5), (161, 121)
    )
    big = DotGrid(2, 2, 2.0, 0.001)  # white paper filling the view, dots outside it
    T = from_rotvec_t(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    grey = render_target(camera, big, T, lighting=Lighting(vignetting=0.3))[..., 0]
    assert grey[60, 80] == round(Lighting().paper)
    assert grey[0, 0] == round(0.7 * Lighting().paper)


def test_a_target_behind_the_camera_leaves_only_background() -> None:
    T = from_rotvec_t(np.zeros(3), np.array([0.0, 0.0, -1.0]))
    img = render_target(vga(), Checkerboard(), T)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    assert np.all(img == round(Lighting().background))


def test_a_noisy_stereo_pair_equals_two_renders_drawing_from_one_rng() -> None:
    left, right = vga(), vga(np.zeros(5))
    T_r_l = from_rotvec_t(np.array([0.0, -0.05, 0.0]), np.array([-0.08, 0.0, 0.0]))
    target, opts = DotGrid(9, 7, 0.05, 0.01), {"noise_std": 2.0, "blur_sigma_px": 0.7}
    img_l, img_r = render_stereo_pair(
        left, right, POSES[0], T_r_l @ POSES[0], target, rng=np.random.default_rng(3), **opts
    )
    rng = np.random.default_rng(3)
    assert np.array_equal(img_l, render_target(left, target, POSES[0], rng=rng, **opts))
    assert np.array_equal(img_r, render_target(right, target, T_r_l @ POSES[0], rng=rng, **opts))


def test_stereo_pair_renders_each_camera_at_its_pose() -> None:
    left, right = vga(), vga(np.zeros(5))
    T_r_l = from_rotvec_t(np.array([0.0, -0.05, 0.0]), np.array([-0.08, 0.0, 0.0]))
    board = Checkerboard(9, 6, 0.04)
    img_l, img_r = render_stereo_pair(left, right, POSES[0], T_r_l @ POSES[0], board)
    assert np.array_equal(img_l, render_target(left, board, POSES[0]))
    assert np.array_equal(img_r, render_target(right, board, T_r_l @ POSES[0]))


def test_bad_arguments_are_refused_with_a_clear_message() -> None:
    with pytest.raises(InvalidInputError, match="supersample"):
        render_target(vga(), Checkerboard(), POSES[0], supersample=0)
    with pytest.raises(InvalidInputError, match="4x4"):
        render_target(vga(), Checkerboard(), np.eye(3))
