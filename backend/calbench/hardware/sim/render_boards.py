"""Render any board (ChArUco, circle grids, and the others) through a distorted camera, from its
printed layout.

The board's ink (`vision.board_layout`) is rasterised once into a fine grey texture (exact area
coverage for the squares and marker cells, anti-aliased dots), TEXELS_PER_M texels per metre by
default. Every pixel is then box filtered from supersample x supersample sub-pixel rays: each
sub-pixel's ray is the pixel centre's cached ray (hardware/sim/rays.py) moved along the ray
Jacobian, met with the target plane through the pose's homography, and the texture sampled there
bilinearly (`cv2.remap`); rays that miss the paper see the background grey. Then the lighting
levels, a Gaussian blur and seeded noise, as `render.render_target`. The result is an
approximation of the exact coverage `render_target` computes for checkerboards and dot grids: its
edges are placed to a fraction of a texel (0.1 mm at the default, a small fraction of a pixel
for boards that fill a good part of the image), which is what makes a rendered ChArUco or
asymmetric circle-grid view usable as ground truth.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.hardware.sim.rays import ray_grid
from calbench.hardware.sim.render import Lighting, check_options, pose_homography
from calbench.vision.board_layout import board_layout, rasterise_layout
from calbench.vision.camera import CameraModel
from calbench.vision.targets import Board

TEXELS_PER_M = 10000.0
"""Default texture resolution: 0.1 mm texels."""
MAX_TEXELS = 4096
"""The longest side of a texture `board_texels_per_m` allows (a large board's 0.1 mm texture
would take hundreds of MB)."""


def board_texels_per_m(board: Board, max_texels: int = MAX_TEXELS) -> float:
    """TEXELS_PER_M, or fewer so that the board's paper fits `max_texels` texels (an A1 board:
    0.2 mm texels, still a small fraction of a pixel where it fills the image)."""
    return min(TEXELS_PER_M, max_texels / max(board_layout(board).size))


@lru_cache(maxsize=8)
def _texture(board: Board, texels_per_m: float) -> NDArray[np.float32]:
    """Ink coverage texture (H, W) float32, 0 paper .. 1 ink (cached per board)."""
    return 1.0 - rasterise_layout(board_layout(board), texels_per_m, paper=1.0, ink=0.0)


def render_board(
    camera: CameraModel,
    board: Board,
    T_c_g: ArrayLike,
    *,
    supersample: int = 4,
    blur_sigma_px: float = 0.0,
    noise_std: float = 0.0,
    lighting: Lighting | None = None,
    rng: np.random.Generator | None = None,
    texels_per_m: float = TEXELS_PER_M,
) -> NDArray[np.uint8]:
    """Render `board` posed at T_c_g (4, 4; target frame to camera, metres) seen by `camera`.

    Returns a uint8 BGR image (H, W, 3) of `camera.image_size`: paper and ink at the lighting's
    levels (default `Lighting()`; its gain field is not applied), the background outside the
    paper; `blur_sigma_px` a Gaussian blur's std in pixels, `noise_std` the std in grey levels of
    additive Gaussian noise drawn from `rng` (default seeded with 0). A board seen from behind
    renders as blank paper.
    """
    check_options(supersample, blur_sigma_px, noise_std)
    Hinv, front = pose_homography(T_c_g)
    light = lighting or Lighting()
    rays = ray_grid(camera)
    h, w = rays.valid.shape
    layout = board_layout(board)
    x0, y0, _, _ = layout.paper
    tex = _texture(board, float(texels_per_m))
    ink = np.zeros((h, w), np.float32)
    paper = np.zeros((h, w), np.float32)
    s = int(supersample)
    # a board seen edge-on (no homography) leaves only the background
    offsets = (np.arange(s) + 0.5) / s - 0.5 if Hinv is not None else []
    jac = rays.jac.astype(np.float64)
    for ov in offsets:
        for ou in offsets:
            x = rays.xy[..., 0] + jac[..., 0] * ou + jac[..., 1] * ov
            y = rays.xy[..., 1] + jac[..., 2] * ou + jac[..., 3] * ov
            wh = Hinv[2, 0] * x + Hinv[2, 1] * y + Hinv[2, 2]
            hit = (wh > 1e-9) & rays.valid
            wh = np.where(hit, wh, 1.0)
            X = (Hinv[0, 0] * x + Hinv[0, 1] * y + Hinv[0, 2]) / wh
            Y = (Hinv[1, 0] * x + Hinv[1, 1] * y + Hinv[1, 2]) / wh
            # texel j's centre lies at x0 + (j + 0.5) / s: remap's coordinate j is that centre
            mu = np.where(hit, (X - x0) * texels_per_m - 0.5, -10.0).astype(np.float32)
            mv = np.where(hit, (Y - y0) * texels_per_m - 0.5, -10.0).astype(np.float32)
            on = cv2.remap(
                np.ones_like(tex),
                mu,
                mv,
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=0.0,
            )
            paper += on
            if front:
                ink += cv2.remap(
                    tex, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
                )
    n = float(s * s)
    img = (
        light.background
        + (light.paper - light.background) * paper / n
        - (light.paper - light.ink) * ink / n
    ).astype(np.float32)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
    if noise_std > 0:
        gen = rng if rng is not None else np.random.default_rng(0)
        img += gen.normal(0.0, noise_std, img.shape).astype(np.float32)
    grey = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def partial_view(T_c_g: ArrayLike, board: Board, fraction: float, direction: float):
    """A pose (4, 4) like T_c_g with the board slid in its own plane by `fraction` of its width
    (height) along the in-plane direction `direction` (rad from the board's x axis), so that
    part of it leaves the image (a view that reaches the image's edge with its corners)."""
    T = np.array(T_c_g, dtype=np.float64)
    w, h = board_layout(board).size
    shift = fraction * np.array([w * np.cos(direction), h * np.sin(direction), 0.0])
    T[:3, 3] += T[:3, :3] @ shift
    return T


def render_views(
    camera: CameraModel,
    board: Board,
    poses: list[NDArray[np.float64]],
    *,
    noise_std: float = 1.0,
    blur_sigma_px: float = 0.5,
    supersample: int = 3,
    seed: int = 0,
) -> list[NDArray[np.uint8]]:
    """`render_board` of each pose, with seeded noise (one generator for the set)."""
    rng = np.random.default_rng(seed)
    return [
        render_board(
            camera,
            board,
            T,
            supersample=supersample,
            blur_sigma_px=blur_sigma_px,
            noise_std=noise_std,
            rng=rng,
        )
        for T in poses
    ]
