"""Next best view for the intrinsics capture: the board pose that would most reduce the
predicted uncertainty of the camera's projection over the image (issue 10, point 4; after
mrcal's study of projection uncertainty).

The views so far give the information S (m, m) of the intrinsics (fx, fy, cx, cy, the free
distortion coefficients) at unit pixel noise, marginal over the views' own poses
(`intrinsic_information`: the Schur complement of the bundle's normal equations). It is a sum
over views, so a further view at pose T adds its own term S_T (its pose estimated too), and
the covariance after it is pixel_std^2 (S + S_T)^-1. The projection uncertainty is read on a
grid of pixels over the image: each is unprojected by the current camera to a point at the
views' working distance (the median depth of the board centres), and the std of its
projection through the uncertain intrinsics is sqrt(trace(J C J^T)) px, J = d pixel / d
intrinsics; the figure is that std's RMS over the grid. The hint is the candidate pose (the
whole board in view with a margin, within MAX_TILT of facing the camera, at 0.7-1.3 times the
working distance) with the least figure after it.

An approximation, said here: this is the uncertainty of projecting a point fixed in the camera
frame. mrcal also lets the reference frame follow the poses, which lowers the figure near where
the board was (cx and a rotation trade off) but ranks the candidates alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_R_t
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.intrinsics.calibrate import DISTORTION_MODELS, intrinsic_information

MAX_TILT = np.radians(45.0)
"""Largest angle between the board's normal and the optical axis among the candidates, rad."""

MARGIN = 0.03
"""Least distance of the board's points from the image border, as a fraction of the width."""


@dataclass(frozen=True)
class ViewHint:
    """Where to put the board next. T_c_g (4, 4): the pose (board frame to camera, m);
    centre_px (2,): where the board's centre lands in the image; distance_m: its depth;
    tilt_rad: the angle between the board's normal and the optical axis; tilt_axis (2,): the
    unit direction in the image (x right, y down) about which the board is turned;
    current_px and predicted_px: the RMS projection std over the image (module docstring)
    before and after this view, px, for the pixel noise given."""

    T_c_g: NDArray[np.float64]
    centre_px: NDArray[np.float64]
    distance_m: float
    tilt_rad: float
    tilt_axis: NDArray[np.float64]
    current_px: float
    predicted_px: float


def _free_columns(distortion: str) -> tuple[list[int], int]:
    free = DISTORTION_MODELS[distortion]
    return [6, 7, 8, 9] + [10 + i for i in free], 8 if max(free, default=0) >= 5 else 5


def projection_std(camera: CameraModel, covariance: ArrayLike, distance: float, *,
                   distortion: str = "k1k2p1p2k3", grid: tuple[int, int] = (8, 6)
                   ) -> NDArray[np.float64]:  # fmt: skip
    """The std (px) of the projection of points at `distance` m in front of the camera, seen at
    a grid (cols x rows) of pixels over the image, through intrinsics of `covariance` (m, m) on
    (fx, fy, cx, cy, the free coefficients of `distortion`): (rows, cols)."""
    cols, n_dist = _free_columns(distortion)
    C = np.asarray(covariance, dtype=np.float64)
    if C.shape != (len(cols), len(cols)):
        raise InvalidInputError(f"covariance must be ({len(cols)}, {len(cols)}) for "
                                f"{distortion!r}, got {C.shape}")  # fmt: skip
    w, h = camera.image_size
    u, v = np.meshgrid((np.arange(grid[0]) + 0.5) * w / grid[0] - 0.5,
                       (np.arange(grid[1]) + 0.5) * h / grid[1] - 0.5)  # fmt: skip
    px = np.stack([u.ravel(), v.ravel()], axis=1)
    dist = np.zeros(n_dist)
    dist[: min(n_dist, len(camera.dist))] = camera.dist[:n_dist]
    xy = cv2.undistortPoints(px.reshape(-1, 1, 2), camera.K, dist).reshape(-1, 2)
    points = np.column_stack([xy, np.ones(len(xy))]) * distance
    _, J = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.K, dist)
    Ji = J[:, cols].reshape(len(points), 2, len(cols))
    var = np.einsum("nij,jk,nik->n", Ji, C, Ji)
    return np.sqrt(np.clip(var, 0.0, None)).reshape(grid[1], grid[0])


def _corner_ray(camera: CameraModel) -> float:
    """The largest distance from the axis (normalised, z = 1) of a ray that lands in the
    image: the radius at which the radial distortion brings a ray to the image's farthest
    corner, or sooner, where the distortion stops growing (beyond it, it folds back). Read
    off the radial map on a fine grid (the tangential terms are small beside it)."""
    d = np.zeros(8)
    d[: min(8, len(camera.dist))] = camera.dist[:8]
    r = np.linspace(0.0, 4.0, 4001)[1:]
    r2 = r * r
    radial = (1 + d[0] * r2 + d[1] * r2**2 + d[4] * r2**3) / (1 + d[5] * r2 + d[6] * r2**2
                                                                + d[7] * r2**3)  # fmt: skip
    r_d = r * radial
    grows = np.nonzero(np.diff(r_d) <= 0)[0]
    end = len(r) if len(grows) == 0 else int(grows[0]) + 1
    w, h = camera.image_size
    corners = np.array([[0.0, 0.0, 1.0], [w - 1.0, 0.0, 1.0], [w - 1.0, h - 1.0, 1.0],
                        [0.0, h - 1.0, 1.0]])  # fmt: skip
    reach = np.linalg.norm((corners @ np.linalg.inv(camera.K).T)[:, :2], axis=1).max()
    inside = np.nonzero(r_d[:end] >= reach)[0]
    return float(r[inside[0]] if len(inside) else r[end - 1])


def _in_view(camera: CameraModel, r_max: float, points_c: NDArray[np.float64]) -> bool:
    """Whether every point (M, 3) of the camera frame is in front and inside the image with
    MARGIN. A strong barrel polynomial folds back beyond the image (points far outside
    project inside), so the points' rays must also be no farther off the axis than the image
    corners' (r_max, `_corner_ray`)."""
    if np.any(points_c[:, 2] <= 0.0):
        return False
    if np.any(np.linalg.norm(points_c[:, :2] / points_c[:, 2:], axis=1) > r_max):
        return False
    uv = project_points(camera, points_c)
    w, h = camera.image_size
    m = MARGIN * w
    return bool((uv.min(axis=0) > m).all() and uv[:, 0].max() < w - m
                and uv[:, 1].max() < h - m)  # fmt: skip


def candidate_poses(camera: CameraModel, object_points: ArrayLike, distance: float, n: int,
                    rng: np.random.Generator, *, outline: ArrayLike | None = None,
                    also_seen_by: Sequence[tuple[CameraModel, ArrayLike]] = ()
                    ) -> list[NDArray[np.float64]]:  # fmt: skip
    """n board poses (4, 4) with the whole board in view (MARGIN) and within MAX_TILT of
    facing the camera: the centre at a uniform pixel of the image's middle 70 %, 0.7-1.3 x
    `distance` m deep, tilted about a uniform axis in the image plane, turned up to 0.3 rad.
    outline: the board points (M, 3) m that must be in view (default the object points: give
    the printed corners where the detector needs the whole board); also_seen_by: other cameras
    o as (camera, T_o_c (4, 4)) that must see the outline too (a stereo view)."""
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    edge = obj if outline is None else np.asarray(outline, dtype=np.float64).reshape(-1, 3)
    views = [(cam, _corner_ray(cam), np.asarray(T, dtype=np.float64))
             for cam, T in [(camera, np.eye(4)), *also_seen_by]]  # fmt: skip
    centre = obj.mean(axis=0)
    w, h = camera.image_size
    out: list[NDArray[np.float64]] = []
    for _ in range(200 * n):
        if len(out) == n:
            break
        pixel = np.array([[rng.uniform(0.15, 0.85) * w, rng.uniform(0.15, 0.85) * h]])
        xy = cv2.undistortPoints(pixel.reshape(1, 1, 2), camera.K, camera.dist).reshape(2)
        depth = rng.uniform(0.7, 1.3) * distance
        axis = rng.normal(size=2)
        tilt = np.append(axis / np.linalg.norm(axis), 0.0) * rng.uniform(0.0, MAX_TILT)
        R = cv2.Rodrigues(tilt)[0] @ cv2.Rodrigues(np.array([0.0, 0.0, rng.uniform(-0.3, 0.3)]))[0]
        T = from_R_t(R, np.append(xy, 1.0) * depth - R @ centre)
        if all(_in_view(cam, r_max, edge @ (T_o @ T)[:3, :3].T + (T_o @ T)[:3, 3])
               for cam, r_max, T_o in views):
            out.append(T)
    if not out:
        raise InvalidInputError("no board pose keeps this board in view: is it larger than "
                                "the image at this distance?")  # fmt: skip
    return out


def _rms(x: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(x**2)))


def next_best_view(
    camera: CameraModel,
    T_c_g: Sequence[ArrayLike],
    object_points: ArrayLike,
    *,
    distortion: str = "k1k2p1p2k3",
    pixel_std: float = 1.0,
    n_candidates: int = 300,
    seed: int = 0,
    outline: ArrayLike | None = None,
    also_seen_by: Sequence[tuple[CameraModel, ArrayLike]] = (),
) -> ViewHint:
    """The board pose among `n_candidates` (`candidate_poses`, seeded) that, added to the views
    so far (T_c_g (4, 4) each, of the board whose points are object_points (N, 3) m, through
    `camera`, the current estimate), leaves the least RMS projection std over the image
    (module docstring). With fewer views than the intrinsics need, the information is
    regularised by 1e-9 of its diagonal, so the hint then fills the missing directions first.
    outline and also_seen_by: what must stay in view, as in `candidate_poses`."""
    if len(T_c_g) < 1:
        raise InvalidInputError("a next view needs at least one view so far")
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    S = intrinsic_information(camera, T_c_g, [obj] * len(T_c_g), distortion=distortion)
    # relative to each parameter's own information: theirs span ten orders of magnitude
    ridge = np.diag(1e-9 * np.maximum(np.diag(S), 1e-300))
    depths = [float((np.asarray(T)[:3, :3] @ obj.mean(axis=0) + np.asarray(T)[:3, 3])[2])
              for T in T_c_g]  # fmt: skip
    distance = float(np.median(depths))

    def figure(info: NDArray[np.float64]) -> float:
        C = pixel_std**2 * np.linalg.inv(info + ridge)
        return _rms(projection_std(camera, C, distance, distortion=distortion))

    candidates = candidate_poses(camera, obj, distance, n_candidates,
                                 np.random.default_rng(seed), outline=outline,
                                 also_seen_by=also_seen_by)  # fmt: skip
    scores = [figure(S + intrinsic_information(camera, [T], [obj], distortion=distortion))
              for T in candidates]  # fmt: skip
    best = candidates[int(np.argmin(scores))]
    normal = best[:3, 2]
    axis = np.cross([0.0, 0.0, 1.0], normal)[:2]
    norm = float(np.linalg.norm(axis))
    c = best[:3, :3] @ obj.mean(axis=0) + best[:3, 3]
    return ViewHint(
        T_c_g=best,
        centre_px=project_points(camera, obj.mean(axis=0)[None], best)[0],
        distance_m=float(c[2]),
        tilt_rad=float(np.arccos(np.clip(normal[2], -1.0, 1.0))),
        tilt_axis=axis / norm if norm > 1e-12 else np.array([1.0, 0.0]),
        current_px=figure(S),
        predicted_px=float(min(scores)),
    )
