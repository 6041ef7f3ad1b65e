"""Time the ray-cast renderer on a 1920x1200 stereo pair against a naive texture warp.

Baseline (same process): cv2.warpPerspective (INTER_LINEAR) of a high-resolution texture of
the same target (one texel per 0.25 mm) through the pinhole homography, with no lens
distortion and no supersampling, for both cameras: about the cheapest way to get a target image
at all. Cases: the checkerboard (sharp, and blurred + noisy), the dot grid and the circular dot
array (blurred + noisy), three poses each; best of N and median, with the load average, since
the machine is shared. The issue's target is a stereo pair in <= 100 ms. Also prints the corner
accuracy of the rendered pair (findChessboardCornersSB against project_points) and the cold
cost of the cached ray grid.

Run: .venv/bin/python bench/bench_render.py
"""

from __future__ import annotations

import os
import time

import cv2
import numpy as np

from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render import ray_grid, render_stereo_pair
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.targets import Checkerboard, CircularDotArray, DotGrid, PlanarTarget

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
REPEATS = 7


def _texture(target: PlanarTarget) -> np.ndarray:
    """The target's paper (grey levels) at one texel per TEXEL, texel (0, 0) at its top left."""
    w, h = target.extent
    if isinstance(target, Checkerboard):
        w, h = w + 2 * target.square, h + 2 * target.square  # the white margin
    X = (np.arange(int(round(w / TEXEL))) + 0.5) * TEXEL - w / 2
    Y = ((np.arange(int(round(h / TEXEL))) + 0.5) * TEXEL - h / 2)[:, None]
    if isinstance(target, Checkerboard):
        ex, ey = target.extent
        a, b = np.floor((X + ex / 2) / target.square), np.floor((Y + ey / 2) / target.square)
        ink = (np.abs(X) < ex / 2) & (np.abs(Y) < ey / 2) & ((a + b) % 2 == 0)
    else:
        centres = target.object_points()[:, :2]
        ink = np.zeros((Y.size, X.size), bool)
        for cx, cy in centres:  # one pass per dot over its own small window
            c0, c1 = np.searchsorted(X, [cx - target.dot_radius, cx + target.dot_radius])
            r0, r1 = np.searchsorted(Y[:, 0], [cy - target.dot_radius, cy + target.dot_radius])
            win = (X[c0:c1] - cx) ** 2 + (Y[r0:r1] - cy) ** 2 < target.dot_radius**2
            ink[r0:r1, c0:c1] |= win
    return np.where(ink, 25, 225).astype(np.uint8)


def _warp(camera: CameraModel, tex: np.ndarray, T: np.ndarray) -> np.ndarray:
    h, w = tex.shape
    tex_to_target = np.array(
        [[TEXEL, 0, -w * TEXEL / 2 + TEXEL / 2], [0, TEXEL, -h * TEXEL / 2 + TEXEL / 2], [0, 0, 1]]
    )
    H = camera.K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ tex_to_target
    img = cv2.warpPerspective(tex, H, camera.image_size, flags=cv2.INTER_LINEAR, borderValue=128)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _times(fn) -> np.ndarray:
    fn()  # warm the caches (ray grids are timed separately, label textures are built once)
    out = []
    for _ in range(REPEATS):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return np.array(out)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    print(f"load average before: {_load()} ({os.cpu_count()} cores)")
    t = time.perf_counter()
    ray_grid(LEFT), ray_grid(RIGHT)
    print(f"ray grids of both cameras (cold, cached afterwards): {time.perf_counter() - t:.2f} s")
    noisy = {"blur_sigma_px": 0.8, "noise_std": 2.0, "rng": np.random.default_rng(0)}
    cases = [(BOARD, "checkerboard 9x6, sharp", {}), (BOARD, "checkerboard 9x6, blur+noise", noisy),
             (DotGrid(), "dot grid 17x13, blur+noise", noisy),
             (CircularDotArray(), "circular dots 49, blur+noise", noisy)]  # fmt: skip
    print(f"stereo pair 1920x1200 (ms, best of {REPEATS} / median) vs naive warp of both images")
    worst = 0.0
    for target, name, opts in cases:
        tex = _texture(target)
        for i, T in enumerate(POSES):
            ours = _times(
                lambda T=T, target=target, opts=opts: render_stereo_pair(
                    LEFT, RIGHT, T, T_R_L @ T, target, **opts
                )
            )
            base = _times(lambda T=T, tex=tex: (_warp(LEFT, tex, T), _warp(RIGHT, tex, T_R_L @ T)))
            worst = max(worst, float(np.median(ours)))
            o, b = ours * 1e3, base * 1e3
            print(
                f"  {name:29s} pose {i}: ours {o.min():5.1f} / {np.median(o):5.1f},"
                f" warp {b.min():5.1f} / {np.median(b):5.1f},"
                f" ratio {o.min() / b.min():4.1f} / {np.median(o) / np.median(b):4.1f}"
            )
    print(f"slowest median stereo pair: {worst * 1e3:.1f} ms (target <= 100 ms)")
    print(f"load average after: {_load()}")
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
