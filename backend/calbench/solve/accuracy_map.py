"""The predicted positioning accuracy over a module's workspace: the verification step's map.

What "positioning accuracy" means here: the harvester sees a fruit with the stereo rig and
sends the arm to it. The tool ends up off the fruit by the error of the chain
p_b = T_b_w T_w_r p_r and the arm's inverse kinematics, with four independent first-order
terms (solve.uncertainty's module docstring), each from its own calibration data:

1. the rig's T_r_l (`rig_point_covariance_w`: a fruit triangulated from fixed pixels moves
   when T_r_l is off; the stereo bundle's cov_rig);
2. T_w_r, the camera-to-world fit of the dot grid (`transform_jacobian` of T_w_r at the
   fruit's right-camera point, with its covariance from `camera_to_world_cov`);
3. T_b_w, the integration's rigid fit, and
4. the arm's calibrated parameters (`ArmUncertainty`), as the transform endpoint's
   point_base_std carries them.

Terms 3 and 4 are what the scheduler's point_base_std reports for a world point it already
has (`cov_commanded`, the accuracy of driving the tool to a known world point, which is what
the verification step measures); with 1 and 2 added, `cov_fruit` is the accuracy of reaching
a fruit the cameras see, the map's value. The fruit detector's own pixel noise is left out:
it is the detector's, not the calibration's, and the scheduler adds it per detection. Terms 1
and 2 are summed as independent although T_w_r was fitted to points the rig triangulated
(their errors partly cancel near the reference plate): a slight overestimate there.

The map's number per point is the 3D std sqrt(trace C) (m): the RMS length of the
positioning error, so a measured error vector e has E|e|^2 = trace C. A grid point is masked
(NaN) where either camera does not see it (behind a camera, outside an image, or where the lens
model folds over) or the arm cannot reach it within its joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import check_transform, compose, invert, transform_points
from calbench.geometry.so3 import skew
from calbench.robot.model import as_point_batch
from calbench.solve.uncertainty import (
    ArmUncertainty,
    rig_point_covariance_w,
    transform_jacobian,
    transform_points_with_std,
)
from calbench.vision.camera import (
    CameraModel,
    project_points,
    undistort_points,
    unproject_points,
)

__all__ = [
    "AccuracyMap",
    "CalibrationUnderTest",
    "PositioningAccuracy",
    "camera_to_world_cov",
    "positioning_accuracy",
    "positioning_accuracy_map",
    "seen_by_both",
]

_FOLD_TOL = 1e-6
"""Normalised image coordinates a projected point must come back to through the inverse lens
model: beyond the lens model's valid field the distortion polynomial folds over and a point
far outside the view projects into the image."""


@dataclass(frozen=True)
class CalibrationUnderTest:
    """The calibration the verification step checks, with the covariances it was solved with.

    camera_l, camera_r and T_r_l (4, 4) m: the rig; cov_rig (6, 6): of T_r_l's (rotation
    vector rad, translation m), StereoResult.cov_rig; T_w_r (4, 4) and cov_w_r (6, 6); T_b_w
    (4, 4) and cov_b_w (6, 6), both as RigidFit.cov (a left perturbation of the rotation, then
    the translation: p = exp([dphi]) R p + t + dt); arm: the calibrated arm and its parameters'
    covariance.
    """

    camera_l: CameraModel
    camera_r: CameraModel
    T_r_l: NDArray[np.float64]
    cov_rig: NDArray[np.float64]
    T_w_r: NDArray[np.float64]
    cov_w_r: NDArray[np.float64]
    T_b_w: NDArray[np.float64]
    cov_b_w: NDArray[np.float64]
    arm: ArmUncertainty

    def __post_init__(self) -> None:
        for name in ("T_r_l", "T_w_r", "T_b_w"):
            object.__setattr__(self, name, check_transform(getattr(self, name), name))
        for name in ("cov_rig", "cov_w_r", "cov_b_w"):
            C = np.asarray(getattr(self, name), dtype=np.float64)
            if C.shape != (6, 6) or not np.all(np.isfinite(C)):
                raise InvalidInputError(f"{name} must be a finite (6, 6) matrix, got {C.shape}")
            object.__setattr__(self, name, C)


@dataclass(frozen=True)
class PositioningAccuracy:
    """Predicted accuracy at world points (N, 3) m (module docstring): cov_fruit and
    cov_commanded (N, 3, 3) m^2 in the base frame; std and std_commanded (N,) m, the 3D std
    sqrt(trace), NaN where masked; seen (N,) by both cameras; reachable (N,) by the arm."""

    points_w: NDArray[np.float64]
    cov_fruit: NDArray[np.float64]
    cov_commanded: NDArray[np.float64]
    std: NDArray[np.float64]
    std_commanded: NDArray[np.float64]
    seen: NDArray[np.bool_]
    reachable: NDArray[np.bool_]


@dataclass(frozen=True)
class AccuracyMap:
    """The accuracy on horizontal slices of the workspace: x_w (nx,), y_w (ny,) and
    heights_w (H,) m, world frame (a slice is the plane z_w = height); accuracy over the grid
    points in the order (H, ny, nx) flattened; std (H, ny, nx) m, NaN where masked."""

    x_w: NDArray[np.float64]
    y_w: NDArray[np.float64]
    heights_w: NDArray[np.float64]
    accuracy: PositioningAccuracy

    @property
    def std(self) -> NDArray[np.float64]:
        return self.accuracy.std.reshape(len(self.heights_w), len(self.y_w), len(self.x_w))


def camera_to_world_cov(T_w_g: ArrayLike, T_r_g: ArrayLike, cov_r_g: ArrayLike
                        ) -> NDArray[np.float64]:
    """The (6, 6) covariance of T_w_r = T_w_g T_r_g^-1 (RigidFit.cov's convention) from that of
    the camera-to-world step's rigid fit T_r_g (4, 4) of the grid onto its triangulated dots,
    the plate's pose T_w_g (4, 4) held exact. With T_r_g perturbed to (exp([phi]) R, t + tau),
    a point moves in the world by R_w_r ([p_r - t]_x phi - tau), which is T_w_r perturbed by
    phi_w = -R_w_r phi and tau_w = -R_w_r [t]_x phi - R_w_r tau."""
    T_w_r = compose(check_transform(T_w_g, "T_w_g"), invert(check_transform(T_r_g, "T_r_g")))
    C = np.asarray(cov_r_g, dtype=np.float64)
    if C.shape != (6, 6):
        raise InvalidInputError(f"cov_r_g must be a (6, 6) matrix, got {C.shape}")
    R, t = T_w_r[:3, :3], np.asarray(T_r_g)[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = -R
    A[3:, :3] = -R @ skew(t)
    A[3:, 3:] = -R
    return A @ C @ A.T


def seen_by_both(calibration: CalibrationUnderTest, points_w: ArrayLike) -> NDArray[np.bool_]:
    """(N,) whether each world point (N, 3) m is in front of both cameras and projects into
    both images (0 <= u < width, 0 <= v < height) where the lens model is one-to-one."""
    p_w = as_point_batch(points_w, "points_w")
    T_r_w = invert(calibration.T_w_r)
    seen = np.ones(len(p_w), dtype=bool)
    for camera, T_c_w in ((calibration.camera_r, T_r_w),
                          (calibration.camera_l, compose(invert(calibration.T_r_l), T_r_w))):
        p_c = transform_points(T_c_w, p_w)
        front = p_c[:, 2] > 0
        xy = p_c[:, :2] / np.where(front, p_c[:, 2], 1.0)[:, None]
        uv = project_points(camera, np.column_stack([xy, np.ones(len(xy))]))
        w, h = camera.image_size
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        back = np.full_like(xy, np.inf)
        back[inside] = undistort_points(camera, uv[inside])
        seen &= front & inside & np.all(np.abs(back - xy) < _FOLD_TOL, axis=1)
    return seen


def positioning_accuracy(calibration: CalibrationUnderTest, points_w: ArrayLike
                         ) -> PositioningAccuracy:
    """The predicted accuracy (module docstring) at world points (N, 3) m: the commanded
    term is `transform_points_with_std` with T_b_w and the arm; the fruit's adds the rig's and
    T_w_r's terms as its cov_w. Points out of view or reach get NaN std (their covariances
    are still formed, the arm's term left out where unreachable)."""
    cal = calibration
    p_w = as_point_batch(points_w, "points_w")
    p_r = transform_points(invert(cal.T_w_r), p_w)
    J_w_r = transform_jacobian(cal.T_w_r, p_r)
    cov_w = (rig_point_covariance_w(cal.camera_l, cal.camera_r, cal.T_r_l, cal.cov_rig,
                                    cal.T_w_r, p_w)
             + J_w_r @ cal.cov_w_r @ J_w_r.transpose(0, 2, 1))
    commanded = transform_points_with_std(p_w, cal.T_b_w, cal.cov_b_w, arm=cal.arm)
    assert commanded.reachable is not None  # the arm was given
    R = cal.T_b_w[:3, :3]
    cov_fruit = commanded.cov_b + R @ cov_w @ R.T
    seen, reachable = seen_by_both(cal, p_w), commanded.reachable
    ok = seen & reachable

    def std3(cov: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.where(ok, np.sqrt(np.clip(np.trace(cov, axis1=1, axis2=2), 0.0, None)), np.nan)

    return PositioningAccuracy(p_w, cov_fruit, commanded.cov_b, std3(cov_fruit),
                               std3(commanded.cov_b), seen, reachable)


def _footprint(camera: CameraModel, T_w_c: NDArray[np.float64], height: float
               ) -> NDArray[np.float64]:
    """World points (M, 2) xy where the image border's rays meet the plane z_w = height."""
    w, h = camera.image_size
    s = np.linspace(0.0, 1.0, 33)
    border = np.concatenate([np.column_stack([s * (w - 1), np.zeros_like(s)]),
                             np.column_stack([s * (w - 1), np.full_like(s, h - 1)]),
                             np.column_stack([np.zeros_like(s), s * (h - 1)]),
                             np.column_stack([np.full_like(s, w - 1), s * (h - 1)])])
    d = unproject_points(camera, border) @ T_w_c[:3, :3].T
    o = T_w_c[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        k = (height - o[2]) / d[:, 2]
    hit = np.isfinite(k) & (k > 0)
    return o[:2] + k[hit, None] * d[hit, :2]


def positioning_accuracy_map(calibration: CalibrationUnderTest, heights_w: ArrayLike, *,
                             n: int = 31) -> AccuracyMap:
    """The accuracy on the slices z_w = heights_w (H,) m (for example the verification plate's
    heights in the world frame) over one x-y grid of n points along its longer side, square
    cells, spanning the box around both cameras' footprints on every slice (so the masked
    border shows where the view ends)."""
    heights = np.asarray(heights_w, dtype=np.float64).ravel()
    if heights.size == 0 or not np.all(np.isfinite(heights)):
        raise InvalidInputError("heights_w must be one or more finite heights (m)")
    if n < 2:
        raise InvalidInputError(f"the grid needs at least 2 points a side, got n={n}")
    cal = calibration
    T_w_l = compose(cal.T_w_r, cal.T_r_l)
    feet = np.concatenate([_footprint(camera, T_w_c, float(z)) for z in heights
                           for camera, T_w_c in ((cal.camera_r, cal.T_w_r), (cal.camera_l, T_w_l))])
    if len(feet) == 0:
        raise InvalidInputError("the cameras do not look at the slices: no height in heights_w "
                                "lies in front of them")
    lo, hi = feet.min(axis=0), feet.max(axis=0)
    step = float(np.max(hi - lo)) / (n - 1)
    x = lo[0] + step * np.arange(int(np.floor((hi[0] - lo[0]) / step)) + 1)
    y = lo[1] + step * np.arange(int(np.floor((hi[1] - lo[1]) / step)) + 1)
    Z, Y, X = np.meshgrid(heights, y, x, indexing="ij")
    grid = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    return AccuracyMap(x, y, heights, positioning_accuracy(cal, grid))
