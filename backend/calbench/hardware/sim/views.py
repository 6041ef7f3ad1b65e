"""True cameras drawn around a nominal lens, and board poses a technician would present.

`draw_camera` perturbs a nominal camera (focal length by ~1 %, principal point by a few px,
distortion around the lens's nominal coefficients): the simulated truth that a calibration must
find. `board_views` returns checkerboard poses that determine intrinsics well (seed 000 §4.1:
"multiple orientations, covering the entire field of view"): the board centre is placed on a
grid of image positions in turn, tilted 15-40 deg about an in-plane axis that turns from view to
view, at a spread of distances, and kept only when every cell of the board lies inside the
image of each listed camera.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from calbench.errors import DegenerateDataError
from calbench.geometry.se3 import compose, from_rotvec_t
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.targets import Checkerboard, DotGrid, PlanarTarget


def draw_camera(
    rng: np.random.Generator,
    *,
    image_size: tuple[int, int],
    f_px: float,
    dist: Sequence[float],
    f_rel_std: float = 0.01,
    c_std_px: float = 4.0,
) -> CameraModel:
    """A true camera (image_size (w, h) px, square pixels up to 0.2 %) around a nominal focal
    length f_px and distortion `dist` (k1, k2, p1, p2, k3), each coefficient perturbed by 5 %
    of its size plus 2e-4 (the tangential terms)."""
    w, h = image_size
    f = f_px * (1.0 + rng.normal(0.0, f_rel_std))
    fy = f * (1.0 + rng.normal(0.0, 0.002))
    cx = (w - 1) / 2 + rng.normal(0.0, c_std_px)
    cy = (h - 1) / 2 + rng.normal(0.0, c_std_px)
    d = np.asarray(dist, dtype=np.float64)
    d = d * (1.0 + rng.normal(0.0, 0.05, d.size)) + rng.normal(0.0, 2e-4, d.size) * [0, 0, 1, 1, 0]
    K = np.array([[f, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return CameraModel(K=K, dist=d, image_size=(w, h))


def target_outline(target: PlanarTarget) -> NDArray[np.float64]:
    """Points (M, 3) in the target frame that must be seen for a detection: the feature points
    and, for a checkerboard, the outer corners of its squares."""
    pts = target.object_points()
    if isinstance(target, Checkerboard | DotGrid):
        w, h = target.extent
        pad = target.square if isinstance(target, Checkerboard) else 0.0
        w, h = w + pad, h + pad
        corners = np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]]) / 2
        pts = np.vstack([pts, corners])
    return pts


def sees(
    camera: CameraModel, T_c_g: NDArray[np.float64], points_g: NDArray[np.float64], margin_px: float
) -> bool:
    """Whether every point (M, 3) of the target frame lies in front of the camera and inside
    its image with `margin_px`, and the camera faces the printed side."""
    p_c = points_g @ T_c_g[:3, :3].T + T_c_g[:3, 3]
    if np.any(p_c[:, 2] < 0.05) or float(T_c_g[:3, 2] @ T_c_g[:3, 3]) <= 0:
        return False
    uv = project_points(camera, p_c)
    w, h = camera.image_size
    return bool(
        np.all(uv >= margin_px) and np.all(uv[:, 0] <= w - 1 - margin_px)
        and np.all(uv[:, 1] <= h - 1 - margin_px)
    )


def board_views(
    camera: CameraModel,
    target: PlanarTarget,
    n: int,
    rng: np.random.Generator,
    *,
    distance: tuple[float, float],
    also_seen_by: Sequence[tuple[CameraModel, NDArray[np.float64]]] = (),
    tilt_deg: tuple[float, float] = (15.0, 40.0),
    margin_px: float = 8.0,
) -> list[NDArray[np.float64]]:
    """`n` poses T_c_g (4, 4) of `target` in the frame of `camera`, covering its field.

    distance: (near, far) metres of the board centre; also_seen_by: other cameras o as
    (camera, T_o_c) that must see the whole board too (a stereo view). Raises
    DegenerateDataError when the board cannot be placed (the field is too small for it).
    """
    outline = target_outline(target)
    w, h = camera.image_size
    grid = [(fu, fv) for fv in (0.3, 0.5, 0.7) for fu in (0.25, 0.5, 0.75)]
    K_inv = np.linalg.inv(camera.K)
    views: list[NDArray[np.float64]] = []
    for k in range(n):
        for attempt in range(400):
            # Start at this view's cell of the grid; move on, nearer the axis and farther
            # away, when the board does not fit there (a stereo view at the field's edge).
            fu, fv = grid[(k + attempt // 40) % len(grid)]
            ease = attempt / 400
            fu, fv = 0.5 + (fu - 0.5) * (1 - ease), 0.5 + (fv - 0.5) * (1 - ease)
            uv = np.array([fu * w, fv * h, 1.0]) + np.append(rng.normal(0.0, 0.04 * w, 2), 0.0)
            ray = K_inv @ uv
            centre = ray / np.linalg.norm(ray) * rng.uniform(*distance) * (1 + 0.5 * ease)
            axis_angle = np.pi * k / max(n, 1) * 2.3 + rng.normal(0.0, 0.3)
            tilt = np.deg2rad(rng.uniform(*tilt_deg))
            axis = np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
            roll = from_rotvec_t([0.0, 0.0, rng.normal(0.0, np.deg2rad(10.0))], np.zeros(3))
            T_c_g = compose(from_rotvec_t(axis * tilt, centre), roll)
            if sees(camera, T_c_g, outline, margin_px) and all(
                sees(other, compose(T_o_c, T_c_g), outline, margin_px)
                for other, T_o_c in also_seen_by
            ):
                views.append(T_c_g)
                break
        else:
            raise DegenerateDataError(
                f"could not place the {type(target).__name__} inside the image of every camera "
                f"(view {k}, distance {distance} m); the board is too large for the field"
            )
    return views
