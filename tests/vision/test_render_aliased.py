"""render_target's point_samples: aliased edges (each pixel the mean of n x n point samples of
the sharp pattern) that tend to the box-filtered render as n grows."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render import render_target
from calbench.vision.camera import CameraModel
from calbench.vision.targets import Checkerboard

CAMERA = CameraModel(np.array([[500.0, 0, 321.0], [0, 500.0, 238.0], [0, 0, 1]]),
                     [-0.3, 0.1, 0.0, 0.0, 0.0], (640, 480))  # fmt: skip
BOARD = Checkerboard(9, 6, 0.04)
# close enough that the paper fills the image: every edge is between ink and paper
_R = from_rotvec_t([0.12, -0.1, 0.2], [0.0, 0.0, 0.0])[:3, :3]
T = from_rotvec_t([0.12, -0.1, 0.2], [0.0, 0.0, 0.2] - _R @ BOARD.object_points().mean(0))


def grey(img: np.ndarray) -> np.ndarray:
    return img[..., 0].astype(np.float64)


def test_point_samples_quantise_the_edges_and_tend_to_the_box_filter() -> None:
    box = grey(render_target(CAMERA, BOARD, T))
    # one point sample per pixel: ink or paper only (no background in view)
    assert set(np.unique(grey(render_target(CAMERA, BOARD, T, point_samples=1)))) == {25, 225}
    edge = (box > 30) & (box < 220)  # pixels the box filter sees partly covered
    for n, levels in ((1, 2), (2, 5)):
        img = grey(render_target(CAMERA, BOARD, T, point_samples=n))
        # a pixel's level is ink + k / n^2 (paper - ink), k = 0..n^2: n^2 + 1 values
        k = (img[edge] - 25.0) / (225.0 - 25.0) * n * n
        assert np.all(np.abs(k - np.rint(k)) < 0.02)
        assert len(np.unique(np.rint(k))) == levels
    errors = [np.abs(grey(render_target(CAMERA, BOARD, T, point_samples=n)) - box)[edge].mean()
              for n in (2, 4, 8)]  # fmt: skip
    assert errors[0] > errors[1] > errors[2] and errors[2] < 4.0


def test_negative_point_samples_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="point_samples"):
        render_target(CAMERA, BOARD, T, point_samples=-1)
