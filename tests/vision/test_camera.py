"""Camera model: unprojection inverts projection, undistortion, and the projection Jacobians."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.geometry.se3 import from_rotvec_t
from calbench.vision.camera import (
    CameraModel,
    project_points,
    projection_jacobians,
    undistort_image,
    undistort_maps,
    undistort_points,
    unproject_points,
)

K = np.array([[1400.0, 0, 960.0], [0, 1390.0, 600.0], [0, 0, 1]])
CAMERAS = [
    CameraModel(K, [-0.25, 0.1, 0.001, -0.0005, 0.02], (1920, 1200)),
    CameraModel(K, [0.3, -0.1, 0.0005, 0.0002, 0.0, 0.6, -0.05, 0.0], (1920, 1200)),
]


def points_in_view(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    """Points (n, 3) in the camera frame that project inside a 1920x1200 image."""
    z = rng.uniform(0.5, 3.0, n)
    x = rng.uniform(-0.6, 0.6, n) * z
    y = rng.uniform(-0.4, 0.4, n) * z
    return np.column_stack([x, y, z])


@pytest.mark.parametrize("camera", CAMERAS, ids=["plumb_bob", "rational"])
def test_unproject_inverts_project(camera: CameraModel) -> None:
    p = points_in_view(np.random.default_rng(0))
    uv = project_points(camera, p)
    np.testing.assert_allclose(unproject_points(camera, uv, p[:, 2]), p, atol=1e-9)
    rays = unproject_points(camera, uv)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0)
    np.testing.assert_allclose(rays, p / np.linalg.norm(p, axis=1, keepdims=True), atol=1e-11)


def test_undistort_points_gives_the_ideal_pinhole_coordinates() -> None:
    camera = CAMERAS[0]
    p = points_in_view(np.random.default_rng(1))
    xy = undistort_points(camera, project_points(camera, p))
    np.testing.assert_allclose(xy, p[:, :2] / p[:, 2:], atol=1e-11)
    assert undistort_points(camera, np.zeros((0, 2))).shape == (0, 2)


def test_projection_jacobians_match_finite_differences() -> None:
    camera = CAMERAS[0]
    rng = np.random.default_rng(2)
    T = from_rotvec_t([0.2, -0.3, 0.1], [0.05, -0.02, 1.5])
    pts = np.column_stack([rng.uniform(-0.3, 0.3, (20, 2)), np.zeros(20)])
    J = projection_jacobians(camera, pts, T)
    np.testing.assert_allclose(J.pixels, project_points(camera, pts, T))
    rvec = cv2.Rodrigues(T[:3, :3])[0].ravel()
    x0 = np.concatenate([rvec, T[:3, 3], [camera.fx, camera.fy, camera.cx, camera.cy], camera.dist])

    def pixels(x: np.ndarray) -> np.ndarray:
        cam = CameraModel(
            np.array([[x[6], 0, x[8]], [0, x[7], x[9]], [0, 0, 1]]), x[10:], camera.image_size
        )
        return project_points(cam, pts, from_rotvec_t(x[:3], x[3:6])).ravel()

    numeric = np.zeros((40, len(x0)))
    for i in range(len(x0)):
        h = 1e-6 * max(1.0, abs(x0[i]))
        e = np.zeros_like(x0)
        e[i] = h
        numeric[:, i] = (pixels(x0 + e) - pixels(x0 - e)) / (2 * h)
    analytic = np.hstack([J.pose, J.intrinsics, J.dist])
    np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-4)


def test_undistort_maps_send_each_ideal_pixel_to_its_distorted_position() -> None:
    camera = CameraModel(
        K / 4 + np.diag([0, 0, 0.75]), [-0.25, 0.1, 0.001, -0.0005, 0.0], (480, 300)
    )
    map_x, map_y = undistort_maps(camera)
    assert map_x.shape == (300, 480) and map_x.dtype == np.float32
    v, u = np.mgrid[20:280:37, 20:460:53]
    ideal = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)
    xy = (ideal - camera.K[:2, 2]) / [camera.fx, camera.fy]
    rays = np.column_stack([xy, np.ones(len(ideal))])
    expected = project_points(camera, rays)
    got = np.column_stack([map_x[v.ravel(), u.ravel()], map_y[v.ravel(), u.ravel()]])
    np.testing.assert_allclose(got, expected, atol=2e-3)
    image = np.zeros((300, 480, 3), np.uint8)
    assert undistort_image(camera, image).shape == image.shape
