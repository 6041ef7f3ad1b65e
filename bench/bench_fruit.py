"""Fruit localisation speed and stereo calibration accuracy, against baselines in this process.

1. The seed 002 pipeline (HSV blobs in both images, left-right matching, 3D centres) on a
   640x480 stereo pair of synthetic red chilies on a textured green background; baseline: a
   plain `cv2.inRange` + `findContours` + `moments` loop over the two images without matching
   or 3D, and the seed's own 0.053 s per pair (a notebook, reference line only).
2. Stereo calibration on synthetic dot-grid views (17 x 13 at 50 mm, 0.7-0.9 m, 0.3 px noise,
   known intrinsics): our stereo bundle and the seed's linear estimate (8-point F, E, SVD,
   scale) against `cv2.stereoCalibrate(CALIB_FIX_INTRINSIC)` on the same points: RMS errors of
   the baseline and the rotation over seeds, and their ratio; the median time per calibration
   of ours (linear start, SQPnP board poses, Schur-complement Levenberg-Marquardt, covariance
   and evidence) and of OpenCV's, and their ratio.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_fruit.py (on a shared 2-core machine
OpenBLAS threads make numpy's dense products up to 10x slower and the timings erratic).
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.locate import locate_fruit
from calbench.vision.stereo import StereoRig, calibrate_stereo, fit_parallel_focal
from calbench.vision.targets import DotGrid

SEED_SECONDS_PER_PAIR = 0.053  # seed 002, abstract: image processing time per stereo pair

K = np.array([[822.0, 0, 320], [0, 822.0, 240], [0, 0, 1]])
CAM_L = CameraModel(K, np.array([-0.05, 0.01, 0, 0, 0]), (640, 480))
CAM_R = CameraModel(K * [[1.004], [1.004], [1]], np.array([-0.04, 0.01, 0, 0, 0]), (640, 480))
FRUIT = np.array(
    [
        [-0.12, -0.05, 0.45],
        [-0.07, 0.04, 0.35],
        [-0.03, -0.06, 0.55],
        [0.0, 0.05, 0.40],
        [0.04, -0.02, 0.50],
    ]
)  # right frame, metres: seen by both cameras, no two overlapping
RIG = StereoRig(CAM_L, CAM_R, from_rotvec_t([0.002, -0.01, 0.001], [-0.08, 0.0005, 0.001]))


def _scene(rng: np.random.Generator):
    """A stereo pair of chilies (ellipses) at 0.3-0.6 m over leaves and pixel noise."""
    P = FRUIT + rng.uniform(-0.005, 0.005, FRUIT.shape)
    images = []
    for cam, T in ((CAM_L, invert(RIG.T_r_l)), (CAM_R, np.eye(4))):
        img = np.full((480, 640, 3), (40, 120, 45), np.uint8)
        leaf_rng = np.random.default_rng(7)  # the same leaves in both views
        for _ in range(60):
            c = (int(leaf_rng.integers(0, 640)), int(leaf_rng.integers(0, 480)))
            ax = (int(leaf_rng.integers(8, 40)), int(leaf_rng.integers(4, 15)))
            shade = tuple(int(v) for v in leaf_rng.integers([20, 90, 20], [70, 170, 80]))
            cv2.ellipse(img, c, ax, float(leaf_rng.uniform(0, 180)), 0, 360, shade, -1)
        uv = project_points(cam, P, T)
        for (u, v), z in zip(uv, P[:, 2], strict=True):
            axes = (round(16 * 822 * 0.006 / z), round(16 * 822 * 0.025 / z))
            cv2.ellipse(
                img,
                (round(16 * u), round(16 * v)),
                axes,
                0,
                0,
                360,
                (20, 25, 140),
                -1,
                cv2.LINE_AA,
                shift=4,
            )
        noise = rng.normal(0.0, 3.0, img.shape)
        images.append(np.clip(img + noise, 0, 255).astype(np.uint8))
    return images[0], images[1], P


def _plain_loop(left: np.ndarray, right: np.ndarray) -> list:
    """The baseline: mask, contours and moments in both images, no matching and no 3D."""
    out = []
    for img in (left, right):
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, (0, 42, 14), (11, 255, 151)) | cv2.inRange(
            hsv, (175, 42, 14), (180, 255, 151)
        )
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        out.append([cv2.moments(c) for c in contours])
    return out


def _median_times(fns: dict, repeats: int) -> dict:
    """Median seconds per call of each function, interleaved so that load changes hit all."""
    times: dict = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def bench_fruit() -> None:
    rng = np.random.default_rng(0)
    left, right, P = _scene(rng)
    Z = np.arange(0.30, 0.601, 0.01)
    A = np.column_stack([np.zeros_like(Z), np.zeros_like(Z), Z])
    d = project_points(CAM_L, A)[:, 0] - project_points(CAM_R, A, RIG.T_r_l)[:, 0]
    simple = fit_parallel_focal(Z, d, 0.08, principal_point=(320, 240))
    loc = locate_fruit(left, right, rig=RIG)
    err = [np.min(np.linalg.norm(P - p, axis=1)) for p in loc.points_r]
    loc_s = locate_fruit(left, right, simple=simple)
    err_s = [np.min(np.linalg.norm(P - p, axis=1)) for p in loc_s.points_r]
    t = _median_times(
        {
            "rig": lambda: locate_fruit(left, right, rig=RIG),
            "simple": lambda: locate_fruit(left, right, simple=simple),
            "plain": lambda: _plain_loop(left, right),
        },
        300,
    )
    t_rig, t_simple, t_plain = t["rig"], t["simple"], t["plain"]
    print("== fruit localisation, 640x480 pair, 5 chilies ==")
    print(
        f"found {len(loc.fruits)}/5 with the rig, max 3D error {1000 * max(err):.2f} mm; "
        f"simple model (f = {simple.f_px:.1f} px) {len(loc_s.fruits)}/5, "
        f"max error {1000 * max(err_s):.2f} mm"
    )
    print(f"pipeline with rig triangulation: {1000 * t_rig:.2f} ms per pair")
    print(f"pipeline with Z = f L / d:       {1000 * t_simple:.2f} ms per pair")
    print(
        f"baseline inRange+findContours:   {1000 * t_plain:.2f} ms per pair "
        f"(pipeline / baseline = {t_rig / t_plain:.2f}x)"
    )
    print(
        f"seed 002 reference:              {1000 * SEED_SECONDS_PER_PAIR:.1f} ms per pair "
        f"(seed / pipeline = {SEED_SECONDS_PER_PAIR / t_rig:.1f}x, different machine)"
    )


def _views(rng: np.random.Generator, n_views: int, noise: float, board: DotGrid):
    obj = board.object_points()
    views, L, R = [], [], []
    while len(views) < n_views:
        T = from_rotvec_t(
            rng.normal(0, 0.3, 3), [rng.normal(0, 0.05), rng.normal(0, 0.05), rng.uniform(0.7, 0.9)]
        )
        u_r = project_points(CAM_R_WIDE, obj, T)
        u_l = project_points(CAM_L_WIDE, obj, invert(T_WIDE) @ T)
        if not all(np.all((u >= 0) & (u < [1280, 960])) for u in (u_l, u_r)):
            continue
        views.append(obj)
        L.append(u_l + rng.normal(0, noise, u_l.shape))
        R.append(u_r + rng.normal(0, noise, u_r.shape))
    return views, L, R


CAM_L_WIDE = CameraModel(
    np.array([[620.0, 0, 640], [0, 620.0, 480], [0, 0, 1]]),
    np.array([-0.12, 0.04, 0.0005, -0.0003, 0.0]),
    (1280, 960),
)
CAM_R_WIDE = CameraModel(
    np.array([[625.0, 0, 645], [0, 624.0, 476], [0, 0, 1]]),
    np.array([-0.11, 0.035, -0.0002, 0.0004, 0.0]),
    (1280, 960),
)
T_WIDE = from_rotvec_t([0.004, -0.05, 0.002], [-0.15, 0.001, 0.002])


def bench_stereo(n_seeds: int = 20, n_views: int = 10, noise: float = 0.3) -> None:
    board = DotGrid()
    b_true = np.linalg.norm(T_WIDE[:3, 3])
    errs = {"ours": [], "linear (seed 000)": [], "cv2.stereoCalibrate": []}
    times = {"ours": [], "cv2.stereoCalibrate": []}
    for seed in range(n_seeds):
        views, L, R = _views(np.random.default_rng(seed), n_views, noise, board)
        t0 = time.perf_counter()
        res = calibrate_stereo(views, L, R, CAM_L_WIDE, CAM_R_WIDE)
        times["ours"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        out = cv2.stereoCalibrate(
            [o.astype(np.float32) for o in views],
            [u.astype(np.float32) for u in L],
            [u.astype(np.float32) for u in R],
            CAM_L_WIDE.K,
            CAM_L_WIDE.dist,
            CAM_R_WIDE.K,
            CAM_R_WIDE.dist,
            (1280, 960),
            flags=cv2.CALIB_FIX_INTRINSIC,
            criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10),
        )
        times["cv2.stereoCalibrate"].append(time.perf_counter() - t0)
        for name, T in (("ours", res.T_r_l), ("linear (seed 000)", res.T_r_l_linear)):
            errs[name].append(
                (np.linalg.norm(T[:3, 3]) - b_true, rotation_angle(T[:3, :3].T @ T_WIDE[:3, :3]))
            )
        R_cv, t_cv = out[5], out[6].ravel()
        errs["cv2.stereoCalibrate"].append(
            (np.linalg.norm(t_cv) - b_true, rotation_angle(R_cv.T @ T_WIDE[:3, :3]))
        )
    print(
        f"== stereo calibration, {n_seeds} seeds x {n_views} dot-grid views, "
        f"{noise} px noise, baseline {1000 * b_true:.0f} mm =="
    )
    ref = np.sqrt(np.mean(np.square(errs["cv2.stereoCalibrate"]), axis=0))
    for name, e in errs.items():
        rms = np.sqrt(np.mean(np.square(e), axis=0))
        print(
            f"{name:22s} baseline RMS error {1e6 * rms[0]:8.1f} um ({rms[0] / ref[0]:.3f}x cv2)"
            f"   rotation RMS error {1e3 * np.degrees(rms[1]):7.2f} mdeg "
            f"({rms[1] / ref[1]:.3f}x cv2)"
        )
    print(
        f"time per calibration: ours {1000 * np.median(times['ours']):.1f} ms, "
        f"cv2.stereoCalibrate {1000 * np.median(times['cv2.stereoCalibrate']):.1f} ms "
        f"(ours / cv2 = {np.median(times['ours']) / np.median(times['cv2.stereoCalibrate']):.2f}x)"
    )


if __name__ == "__main__":
    bench_fruit()
    bench_stereo()
