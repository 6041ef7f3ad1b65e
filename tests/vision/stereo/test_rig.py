"""calibrate_rig: a rig from image pairs as arrays (no files), and its refusals."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.hardware.sim import render
from calbench.vision.camera import CameraModel
from calbench.vision.stereo import calibrate_rig
from calbench.vision.targets import DotGrid


def _camera(f: float, cx: float, cy: float, k1: float, k2: float) -> CameraModel:
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    return CameraModel(K, np.array([k1, k2, 0.0, 0.0, 0.0]), (640, 480))


CAM_L = _camera(560.0, 320.0, 240.0, -0.1, 0.02)
CAM_R = _camera(565.0, 324.0, 238.0, -0.09, 0.015)
RIG = from_rotvec_t([0.0, -0.03, 0.0], [-0.1, 0.0, 0.0])


def _pairs(n: int, seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    rng = np.random.default_rng(seed)
    left, right = [], []
    for _ in range(n):
        rv = [rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35), rng.uniform(-0.2, 0.2)]
        T_r_g = from_rotvec_t(rv, [0.05, 0.0, rng.uniform(1.3, 1.6)])
        a, b = render.render_stereo_pair(
            CAM_L, CAM_R, invert(RIG) @ T_r_g, T_r_g, DotGrid(), noise_std=2.0, rng=rng
        )
        left.append(a)
        right.append(b)
    return left, right


def test_rendered_pairs_give_the_rig_within_its_std() -> None:
    left, right = _pairs(6)
    cal = calibrate_rig(iter(left), iter(right), DotGrid())
    res = cal.stereo
    assert cal.pairs == tuple(range(6)) and cal.left.found == tuple(range(6))
    assert np.linalg.norm(res.T_r_l[:3, 3] - RIG[:3, 3]) < 4 * np.linalg.norm(res.std["t"])
    assert rotation_angle(res.T_r_l[:3, :3].T @ RIG[:3, :3]) < 4 * res.std["rotation"]


def test_too_few_images_with_the_target_are_refused_naming_the_camera() -> None:
    left, right = _pairs(3)
    blank = np.zeros_like(left[0])
    with pytest.raises(InvalidInputError, match="found in only 2 of 3 right images"):
        calibrate_rig(left, [right[0], blank, right[2]], DotGrid())


def test_images_of_two_sizes_are_refused_naming_the_image() -> None:
    left, right = _pairs(3)
    with pytest.raises(InvalidInputError, match="image b.png is 320x240"):
        calibrate_rig(left, [right[0], right[1][:240, :320]], DotGrid(),
                      names_r=["a.png", "b.png"])
