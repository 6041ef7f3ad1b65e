"""depth_map: synthetic stereo pairs of textured planes and a sphere with known depth."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import ndimage

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert
from calbench.vision.camera import CameraModel, unproject_points
from calbench.vision.locate import find_sphere_in_depth
from calbench.vision.stereo import depth_map

SIZE = (320, 240)
BASELINE = 0.10
SIGMA_D = 0.25  # px, the disparity precision of block matching
CAM_L = CameraModel(
    np.array([[300.0, 0, 162.0], [0, 300.0, 118.0], [0, 0, 1]]),
    np.array([0.03, 0.0, 0.0, 0.0, 0.0]),
    SIZE,
)
CAM_R = CameraModel(
    np.array([[305.0, 0, 158.0], [0, 304.0, 121.0], [0, 0, 1]]),
    np.array([-0.04, 0.0, 0.0, 0.0, 0.0]),
    SIZE,
)


def _rig() -> NDArray[np.float64]:
    """T_r_l: the right camera BASELINE along +x of the left, turned by about 1 degree."""
    rvec = np.radians([0.4, -1.0, 0.3])
    R = from_rotvec_t(rvec, np.zeros(3))[:3, :3]
    return from_rotvec_t(rvec, -R @ np.array([BASELINE, 0.0, 0.0]))


def _texture(rng: np.random.Generator):
    """A band-limited random texture of plane coordinates (metres), values 0..255."""
    cell = 0.004
    grid = ndimage.gaussian_filter(rng.uniform(0, 1, (600, 600)), 0.8, mode="wrap")
    grid = (grid - grid.mean()) / grid.std()

    def sample(s: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        coords = np.stack([t / cell + 300, s / cell + 300])
        return 128 + 45 * ndimage.map_coordinates(grid, coords, order=3, mode="grid-wrap")

    return sample


def _render(camera, T_c_r, hit, texture) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
    """Image (H, W) uint8 of a scene seen by `camera` at T_c_r from the right frame r, and the
    depth along its axis z. hit(origins, rays) -> (ranges, (s, t) surface coordinates)."""
    w, h = camera.image_size
    us, vs = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays_c = unproject_points(camera, np.column_stack([us.ravel(), vs.ravel()]))
    T_r_c = invert(T_c_r)
    rays = rays_c @ T_r_c[:3, :3].T
    lam, (s, t) = hit(np.broadcast_to(T_r_c[:3, 3], rays.shape), rays)
    img = np.where(np.isfinite(lam), texture(np.nan_to_num(s), np.nan_to_num(t)), 20.0)
    z = lam * rays_c[:, 2]
    return np.clip(img, 0, 255).astype(np.uint8).reshape(h, w), z.reshape(h, w)


def _plane(n: NDArray[np.float64], p0: NDArray[np.float64]):
    n = n / np.linalg.norm(n)
    e1 = np.cross([0.0, 1.0, 0.0], n)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)

    def hit(o, rays):
        lam = ((p0 - o) @ n) / (rays @ n)
        p = o + lam[:, None] * rays - p0
        return lam, (p @ e1, p @ e2)

    return hit


def _sphere(c: NDArray[np.float64], radius: float, back):
    """A sphere in front of a background surface `back`; surface coordinates on the sphere
    are R times (longitude, latitude)."""

    def hit(o, rays):
        oc = o - c
        b = np.einsum("ij,ij->i", rays, oc)
        disc = b**2 - (np.einsum("ij,ij->i", oc, oc) - radius**2)
        lam_s = -b - np.sqrt(np.where(disc > 0, disc, np.nan))
        lam_b, (s_b, t_b) = back(o, rays)
        on = np.isfinite(lam_s)
        q = o + np.nan_to_num(lam_s)[:, None] * rays - c
        s = np.where(on, radius * np.arctan2(q[:, 0], -q[:, 2]), s_b)
        t = np.where(on, radius * np.arcsin(np.clip(q[:, 1] / radius, -1, 1)), t_b)
        return np.where(on, lam_s, lam_b), (s, t)

    return hit


def _pair(hit, seed: int):
    texture = _texture(np.random.default_rng(seed))
    T_r_l = _rig()
    left, _ = _render(CAM_L, invert(T_r_l), hit, texture)
    right, z_true = _render(CAM_R, np.eye(4), hit, texture)
    return T_r_l, left, right, z_true


def _sigma_z(z: NDArray[np.float64]) -> NDArray[np.float64]:
    return z**2 * SIGMA_D / (CAM_R.fx * BASELINE)


@pytest.mark.parametrize(
    ("normal", "z0", "num_disparities"),
    [((0.0, 0.0, 1.0), 1.2, 32), ((0.3, 0.15, 1.0), 1.4, 32)],
    ids=["fronto-parallel", "tilted"],
)
def test_depth_map_recovers_a_textured_plane_within_the_disparity_precision(
    normal, z0, num_disparities
):
    hit = _plane(np.array(normal), np.array([0.0, 0.0, z0]))
    T_r_l, left, right, z_true = _pair(hit, 0)
    dm = depth_map(CAM_L, CAM_R, T_r_l, left, right, num_disparities=num_disparities)
    ok = np.isfinite(dm.depth)
    err = (dm.depth - z_true)[ok]
    sigma = _sigma_z(z_true[ok])
    assert dm.valid_fraction > 0.8
    # the error, sub-pixel bias of SGBM's parabola fit included, stays within sigma_z
    assert np.sqrt(np.mean((err / sigma) ** 2)) < 1.0
    assert np.percentile(np.abs(err / sigma), 99) < 3.0


def test_find_sphere_in_depth_locates_a_textured_sphere_in_the_depth_map():
    radius = 0.08
    centre = np.array([0.05, -0.02, 0.7])
    back = _plane(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.2]))
    T_r_l, left, right, _ = _pair(_sphere(centre, radius, back), 1)
    dm = depth_map(CAM_L, CAM_R, T_r_l, left, right, num_disparities=64)
    det = find_sphere_in_depth(dm.depth, CAM_R, centre + 0.03, radius)
    assert det.found and det.centre is not None
    assert np.linalg.norm(det.centre - centre) < float(_sigma_z(np.array(centre[2])))


def test_depth_map_drops_depths_beyond_max_depth():
    hit = _plane(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.2]))
    T_r_l, left, right, _ = _pair(hit, 2)
    near = depth_map(CAM_L, CAM_R, T_r_l, left, right, num_disparities=32, max_depth=1.0)
    far = depth_map(CAM_L, CAM_R, T_r_l, left, right, num_disparities=32, min_depth=1.0)
    assert near.valid_fraction == 0.0
    assert far.valid_fraction > 0.8


def test_depth_map_rejects_an_image_of_the_wrong_size():
    img = np.zeros((240, 320), np.uint8)
    with pytest.raises(InvalidInputError, match="right image must be uint8"):
        depth_map(CAM_L, CAM_R, _rig(), img, img[:, :300])
