"""The simulated stereo rig: true cameras, their extrinsics, and images rendered through them.

The truth is two CameraModels (intrinsics and lens distortion that differ from any nominal
guess) and T_r_l, the left camera in the right (stereo) frame. Where the rig sits is given by a
mount, a function of the module's joint state returning T_w_r (fixed above the arm for the
kiwifruit module, on a neck for Robonaut, on the RV-M1 waist). Planar targets are rendered by
the vision core's `render_target` (supersampled ray casting through the true, distorted
camera, then blur, uneven lighting and pixel noise); other scenes (fruit, the sphere fixture)
are ray cast here from `pixel_rays`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calbench.geometry.se3 import compose, invert
from calbench.hardware.protocols import StereoFrame
from calbench.hardware.sim.faults import SimFaults
from calbench.hardware.sim.plate import Tool
from calbench.hardware.sim.render import Lighting, ray_grid, render_target
from calbench.hardware.sim.render_boards import board_texels_per_m, render_board
from calbench.vision.camera import CameraModel
from calbench.vision.targets import PlanarTarget

# A scene renders one camera's view: (camera, T_c_w, rng) -> uint8 BGR image.
Scene = Callable[[CameraModel, NDArray[np.float64], np.random.Generator], NDArray[np.uint8]]


@dataclass(frozen=True)
class RenderSettings:
    """Image formation: supersampling factor, Gaussian blur (px), pixel noise std (grey
    levels), and the lighting (grey levels, vignetting and a gradient: uneven by default)."""

    supersample: int = 3
    blur_sigma_px: float = 0.6
    noise_std: float = 2.0
    lighting: Lighting = Lighting(vignetting=0.25, gradient=(0.15, -0.1))


@dataclass(frozen=True)
class StereoRigTruth:
    """Right (stereo frame) and left cameras and T_r_l (4, 4), left camera to right camera."""

    left: CameraModel
    right: CameraModel
    T_r_l: NDArray[np.float64]


def pixel_rays(camera: CameraModel) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Rays (H, W, 3) in the camera frame with z = 1 through every pixel centre, through the
    true lens distortion, and (H, W) where the distortion is invertible (the render grid)."""
    grid = ray_grid(camera)
    h, w = grid.valid.shape
    rays = np.concatenate([grid.xy.astype(np.float64), np.ones((h, w, 1))], axis=2)
    return rays, grid.valid


class SimStereoRig:
    """A StereoCamera adapter over the simulated rig; `capture` renders the current scene."""

    def __init__(
        self,
        truth: StereoRigTruth,
        *,
        name: str,
        mount: Callable[[], NDArray[np.float64]],
        rng: np.random.Generator,
        faults: SimFaults | None = None,
        render: RenderSettings | None = None,
    ) -> None:
        self.name = name
        self.truth = truth
        self.mount = mount
        self.faults = faults if faults is not None else SimFaults()
        self.render = render if render is not None else RenderSettings()
        self.scene: Scene | None = None
        self._rng = rng

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of both cameras in pixels."""
        return self.truth.right.image_size

    def T_w_r(self) -> NDArray[np.float64]:
        """Pose of the right camera (stereo frame) in the world frame, now."""
        return self.mount()

    def T_c_w(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(T_l_w, T_r_w): world to left and to right camera, now."""
        T_r_w = invert(self.mount())
        return compose(invert(self.truth.T_r_l), T_r_w), T_r_w

    def capture(self) -> StereoFrame:
        """Render the current scene in both cameras (blank grey without a scene)."""
        self.faults.check_frame(self.name)
        T_l_w, T_r_w = self.T_c_w()
        left = self._render(self.truth.left, T_l_w)
        right = self._render(self.truth.right, T_r_w)
        return StereoFrame(left=left, right=right, t=time.monotonic())

    def render_target_pair(
        self, target: PlanarTarget, T_w_g: NDArray[np.float64]
    ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """Left and right images of `target` posed at T_w_g (4, 4) in the world frame."""
        T_l_w, T_r_w = self.T_c_w()
        return (
            self.target_image(self.truth.left, target, compose(T_l_w, T_w_g)),
            self.target_image(self.truth.right, target, compose(T_r_w, T_w_g)),
        )

    def target_image(
        self, camera: CameraModel, target: Tool, T_c_g: NDArray[np.float64]
    ) -> NDArray[np.uint8]:
        """One camera's image of `target` at T_c_g (target frame to camera frame): the seed's
        tools through the exact-coverage `render_target`, any other board (ChArUco, circle
        grids) through its printed layout (`render_board`, without the lighting's gain field)."""
        r = self.render
        if not isinstance(target, PlanarTarget):
            return render_board(camera, target, T_c_g, supersample=r.supersample,
                                blur_sigma_px=r.blur_sigma_px, noise_std=r.noise_std,
                                lighting=r.lighting, rng=self._rng,
                                texels_per_m=board_texels_per_m(target))
        return render_target(
            camera,
            target,
            T_c_g,
            supersample=r.supersample,
            blur_sigma_px=r.blur_sigma_px,
            noise_std=r.noise_std,
            lighting=r.lighting,
            rng=self._rng,
        )

    def _render(self, camera: CameraModel, T_c_w: NDArray[np.float64]) -> NDArray[np.uint8]:
        if self.scene is None:
            w, h = camera.image_size
            grey = np.full((h, w, 3), 96, dtype=np.uint8)
            noise = self._rng.normal(0.0, self.render.noise_std, grey.shape)
            return np.clip(grey + noise, 0, 255).astype(np.uint8)
        return self.scene(camera, T_c_w, self._rng)
