"""Time the ray-cast renderer on a 1920x1200 stereo pair against a naive texture warp.

Baseline (same process): cv2.warpPerspective (INTER_LINEAR) of a high-resolution checkerboard
texture (one texel per 0.25 mm) through the pinhole homography, with no lens distortion and no
supersampling, for both cameras: about the cheapest way to get a board image at all. Also
prints the corner accuracy of the rendered pair (findChessboardCornersSB against
project_points) and the cold cost of the cached ray grid.

Run: .venv/bin/python bench/bench_render.py
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from calbench.geometry.se3 import from_rotvec_t
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.render import ray_grid, render_stereo_pair
from calbench.vision.targets import Checkerboard, DotGrid

K = np.array([[1400.0, 0, 960], [0, 1400, 600], [0, 0, 1]])
LEFT = CameraModel(K, np.array([-0.25, 0.1, 0.001, -0.0005, 0.0]), (1920, 1200))
RIGHT = CameraModel(
    K * [[1.01], [1.01], [1]], np.array([-0.22, 0.08, 0.0, 0.0005, 0.0]), (1920, 1200)
)
T_R_L = from_rotvec_t(np.array([0.0, -0.04, 0.0]), np.array([-0.12, 0.0, 0.0]))
BOARD = Checkerboard(9, 6, 0.08)
POSES = [
    from_rotvec_t(np.array([0.2, -0.3, 0.1]), np.array([0.03, -0.01, 1.3])),
    from_rotvec_t(np.array([-0.1, 0.35, -0.2]), np.array([-0.1, 0.05, 1.6])),
    from_rotvec_t(np.array([0.05, 0.05, 0.6]), np.array([0.1, 0.0, 1.1])),
]
TEXEL = 0.25e-3  # m


def _texture(board: Checkerboard) -> np.ndarray:
    n = int(round(board.square / TEXEL))
    squares = (np.indices((board.rows + 1, board.cols + 1)).sum(0) % 2).astype(np.uint8)
    tex = np.where(np.kron(squares, np.ones((n, n), np.uint8)) == 0, 25, 225).astype(np.uint8)
    return cv2.copyMakeBorder(tex, n, n, n, n, cv2.BORDER_CONSTANT, value=225)


def _warp(camera: CameraModel, tex: np.ndarray, T: np.ndarray) -> np.ndarray:
    w, h = BOARD.extent[0] + 2 * BOARD.square, BOARD.extent[1] + 2 * BOARD.square
    tex_to_target = np.array(
        [[TEXEL, 0, -w / 2 + TEXEL / 2], [0, TEXEL, -h / 2 + TEXEL / 2], [0, 0, 1]]
    )
    H = camera.K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ tex_to_target
    img = cv2.warpPerspective(tex, H, camera.image_size, flags=cv2.INTER_LINEAR, borderValue=128)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _best_of(fn, repeats: int = 5) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    t = time.perf_counter()
    ray_grid(LEFT), ray_grid(RIGHT)
    print(f"ray grids of both cameras (cold, cached afterwards): {time.perf_counter() - t:.2f} s")
    tex = _texture(BOARD)
    noisy = {"blur_sigma_px": 0.8, "noise_std": 2.0, "rng": np.random.default_rng(0)}
    cases = [(BOARD, "checkerboard 9x6, sharp", {}), (BOARD, "checkerboard 9x6, blur+noise", noisy),
             (DotGrid(), "dot grid 17x13, blur+noise", noisy)]  # fmt: skip
    for target, name, opts in cases:
        for i, T in enumerate(POSES):
            ours = _best_of(
                lambda T=T, target=target, opts=opts: render_stereo_pair(
                    LEFT, RIGHT, T, T_R_L @ T, target, **opts
                )
            )
            base = _best_of(lambda T=T: (_warp(LEFT, tex, T), _warp(RIGHT, tex, T_R_L @ T)))
            print(
                f"{name} pose {i}: stereo pair {ours * 1e3:6.1f} ms,"
                f" naive warp {base * 1e3:5.1f} ms, ratio {ours / base:4.1f}"
            )
    errs = []
    for T in POSES:
        for cam, Tc, img in zip(
            (LEFT, RIGHT),
            (T, T_R_L @ T),
            render_stereo_pair(LEFT, RIGHT, T, T_R_L @ T, BOARD),
            strict=True,
        ):
            found, c = cv2.findChessboardCornersSB(img[..., 0], (9, 6), flags=cv2.CALIB_CB_ACCURACY)
            p = project_points(cam, BOARD.object_points(), Tc)
            errs.append(np.linalg.norm(c.reshape(-1, 1, 2) - p[None], axis=2).min(axis=1))
    e = np.concatenate(errs)
    print(
        f"sharp checkerboard corners vs project_points: rms {np.sqrt(np.mean(e**2)):.4f} px,"
        f" max {e.max():.4f} px over {e.size} corners"
    )


if __name__ == "__main__":
    main()
