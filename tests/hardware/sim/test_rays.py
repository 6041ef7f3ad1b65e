"""The cached ray grid inverts the camera's distortion at every pixel centre
(hardware/sim/rays.py)."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.hardware.sim.rays import ray_grid
from calbench.vision.camera import CameraModel, project_points

STRONG = np.array([-0.35, 0.15, 0.001, -0.0005, -0.02])
RATIONAL = np.array([0.2, -0.05, 0.0008, 0.0004, 0.01, 0.3, 0.02, 0.01])


def vga(dist) -> CameraModel:
    return CameraModel(np.array([[700.0, 0, 330], [0, 700, 235], [0, 0, 1]]), dist, (640, 480))


@pytest.mark.parametrize("dist", [STRONG, RATIONAL], ids=["strong-barrel", "rational"])
def test_ray_grid_reprojects_to_the_pixel_centres(dist) -> None:
    camera = vga(dist)
    grid = ray_grid(camera)
    rays = np.concatenate([grid.xy.reshape(-1, 2), np.ones((grid.valid.size, 1))], axis=1)
    uv = project_points(camera, rays[grid.valid.ravel()])
    v, u = np.nonzero(grid.valid)
    assert grid.valid.mean() > 0.99
    assert np.abs(uv - np.column_stack([u, v])).max() < 1e-4


@pytest.mark.parametrize("dist", [STRONG, RATIONAL], ids=["strong-barrel", "rational"])
def test_ray_jacobian_matches_the_grid_differences(dist) -> None:
    grid = ray_grid(vga(dist))
    inner = grid.valid[1:-1, 1:-1]
    # Central differences over one pixel err by ~ the third derivative (~1e-9 here), far below
    # the 1e-7 (1e-4 of an entry ~ 1 / f) the ray Jacobian is held to.
    dxy_du = (grid.xy[1:-1, 2:] - grid.xy[1:-1, :-2]) / 2
    dxy_dv = (grid.xy[2:, 1:-1] - grid.xy[:-2, 1:-1]) / 2
    jac = grid.jac[1:-1, 1:-1]
    for k, fd in (
        (0, dxy_du[..., 0]),
        (1, dxy_dv[..., 0]),
        (2, dxy_du[..., 1]),
        (3, dxy_dv[..., 1]),
    ):
        assert np.abs(jac[..., k] - fd)[inner].max() < 1e-7


def test_a_non_positive_image_size_is_refused() -> None:
    camera = CameraModel(np.eye(3), np.zeros(5), (0, 480))
    with pytest.raises(InvalidInputError, match="image_size"):
        ray_grid(camera)
