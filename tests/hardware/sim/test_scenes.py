"""Fruit scenes and the sphere fixture's depth map agree with their true 3D positions."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calbench.geometry.se3 import invert
from calbench.hardware.sim import build_modules
from calbench.hardware.sim.sphere import depth_map_points
from calbench.vision.camera import project_points
from calbench.vision.locate import find_sphere_in_depth


@pytest.fixture
def rvm1():
    """A fresh module per test, so that no test sees another's state (~1 ms to build)."""
    return build_modules("rvm1", 0)["m1"]


def _red_mask(image: np.ndarray) -> np.ndarray:
    """Seed 002's chili mask: H 0-11 or 175-180, S 42-255, V 14-151 (OpenCV HSV)."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    return cv2.inRange(hsv, (0, 42, 14), (11, 255, 151)) | cv2.inRange(
        hsv, (175, 42, 14), (180, 255, 151))


def test_red_chilies_pass_the_seed_hsv_mask_where_they_project(rvm1) -> None:
    frame, scene = rvm1.fruit_view(np.random.default_rng(4))
    T_r_w = invert(rvm1.rig.T_w_r())
    T_l_w = invert(rvm1.spec.rig.T_r_l) @ T_r_w
    for camera, image, T in ((rvm1.spec.rig.right, frame.right, T_r_w),
                             (rvm1.spec.rig.left, frame.left, T_l_w)):
        mask = _red_mask(image) > 0
        uv = np.rint(project_points(camera, scene.positions_w, T)).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < mask.shape[1]) & (uv[:, 1] >= 0) & (
            uv[:, 1] < mask.shape[0])
        assert inside.sum() >= 3
        assert mask[uv[inside, 1], uv[inside, 0]].all()
        # The foliage stays outside the mask: red covers only the chilies' small area.
        assert mask.mean() < 0.1


def test_kiwifruit_hang_under_the_canopy_in_view_of_the_rig() -> None:
    module = build_modules("kiwifruit", 1)["m1"]
    scene = module.fruit_scene(np.random.default_rng(5))
    module.show(scene)
    image = module.rig.capture().right
    camera = module.spec.rig.right
    uv = np.rint(project_points(camera, scene.positions_w, invert(module.rig.T_w_r()))).astype(int)
    w, h = camera.image_size
    seen = uv[(uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)]
    assert len(seen) >= 1
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)[seen[:, 1], seen[:, 0]].astype(int)
    # Brown skin (hue ~ 10-25 in OpenCV's 0-180) against the green canopy (hue ~ 60).
    assert np.all((hsv[:, 0] > 5) & (hsv[:, 0] < 30))
    assert np.all(scene.positions_w[:, 2] < scene.T_w_p[2, 3])


def test_sphere_depth_map_points_lie_on_the_fixture() -> None:
    module = build_modules("robonaut", 0)["m1"]
    depth, centre = module.sphere_view(np.random.default_rng(6))
    camera = module.spec.rig.right
    pts = depth_map_points(camera, np.where(depth < centre[2] + 0.2, depth, np.nan))
    r = np.linalg.norm(pts - centre, axis=1)
    radius = module.spec.sphere_radius
    area_px = np.pi * (camera.fx * radius / centre[2]) ** 2
    assert 0.8 * area_px < len(pts) < 1.05 * area_px
    # Disparity noise at z: z^2 s / (f B) with s = 0.25 px, B = 0.1 m.
    sigma_z = centre[2] ** 2 * 0.25 / (camera.fx * 0.1)
    assert np.median(r) == pytest.approx(radius, abs=sigma_z)


def test_sphere_finder_locates_the_fixture_in_the_simulated_depth_map() -> None:
    module = build_modules("robonaut", 0)["m1"]
    depth, centre = module.sphere_view(np.random.default_rng(7))
    camera = module.spec.rig.right
    found = find_sphere_in_depth(depth, camera, centre + [0.02, -0.01, 0.02],
                                 module.spec.sphere_radius)
    assert found.found
    # Thousands of surface points average the per-pixel depth noise (5.5 mm here) down.
    sigma_z = centre[2] ** 2 * 0.25 / (camera.fx * 0.1)
    assert np.linalg.norm(found.centre - centre) < 0.4 * sigma_z
