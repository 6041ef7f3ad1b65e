"""The sphere fixture in the hand (seed 001, Calibration Fixture) and its stereo depth map.

The fixture is a sphere of known radius centred on the arm's tool point. The rig's depth from
disparity is simulated in the right (stereo) camera: every pixel ray is cast against the sphere
and a background plane behind it; the depth is the z coordinate in the camera frame (metres),
with the noise of a disparity found to `disparity_std_px`, sigma_z = z^2 s / (f B) (seed 002
Eq. 1 differentiated), and a fraction of pixels with no match (NaN), as stereo matchers leave.
This is the input of the Sphere Hough finder (vision/locate/sphere.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.hardware.sim.rig import pixel_rays
from calbench.vision.camera import CameraModel


@dataclass(frozen=True)
class DepthMapSettings:
    """Stereo depth: disparity noise (px), baseline (m), background plane depth (m, on the
    optical axis), fraction of unmatched pixels, and a stride (px) to thin the map."""

    disparity_std_px: float = 0.25
    baseline: float = 0.1
    background_z: float = 2.0
    dropout: float = 0.05
    stride: int = 1


def ray_sphere_depth(
    rays: NDArray[np.float64], centre_c: NDArray[np.float64], radius: float
) -> NDArray[np.float64]:
    """Depth z (...,) of the first hit of rays (..., 3) with z = 1 from the camera origin on a
    sphere (centre (3,) m in the camera frame, radius m); inf where the ray misses."""
    a = np.einsum("...i,...i->...", rays, rays)
    b = rays @ centre_c
    c = float(centre_c @ centre_c) - radius * radius
    disc = b * b - a * c
    hit = disc >= 0
    t = np.where(hit, (b - np.sqrt(np.where(hit, disc, 0.0))) / a, np.inf)
    return np.where(t > 0, t, np.inf)


def sphere_depth_map(
    camera: CameraModel,
    centre_c: ArrayLike,
    radius: float,
    rng: np.random.Generator,
    settings: DepthMapSettings | None = None,
) -> NDArray[np.float64]:
    """Depth map (H', W') in metres of the sphere before a background plane, seen by `camera`
    (the right camera; centre_c (3,) m in its frame); NaN where no disparity was found.
    H', W' are the image size divided by `settings.stride`."""
    s = settings if settings is not None else DepthMapSettings()
    rays, valid = pixel_rays(camera)
    rays, valid = rays[:: s.stride, :: s.stride], valid[:: s.stride, :: s.stride]
    z = ray_sphere_depth(rays, np.asarray(centre_c, dtype=np.float64), radius)
    z = np.minimum(z, s.background_z)
    sigma = z * z * s.disparity_std_px / (camera.fx * s.baseline)
    z = z + rng.normal(0.0, 1.0, z.shape) * sigma
    z[~valid | (rng.random(z.shape) < s.dropout)] = np.nan
    return z


def depth_map_points(
    camera: CameraModel, depth: NDArray[np.float64], stride: int = 1
) -> NDArray[np.float64]:
    """The 3D points (M, 3) m in the camera frame of the finite pixels of a depth map."""
    rays, _ = pixel_rays(camera)
    rays = rays[::stride, ::stride]
    ok = np.isfinite(depth)
    return rays[ok] * depth[ok][:, None]
