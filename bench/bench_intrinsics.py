"""Camera intrinsics end to end (detection + solve) against the plain OpenCV pipeline.

1. 50 rendered 1920x1200 views (hardware/sim/render.py, blur 0.7 px, pixel noise 2 grey levels) of
   the 9x6, 80 mm board through a distorted camera. calbench: detect_chessboard +
   calibrate_intrinsics (distortion="auto"). OpenCV: findChessboardCorners + cornerSubPix
   (11x11) + calibrateCamera with default flags. Reported: ms per view and per solve, corner
   error and parameter errors against the truth.
   OpenCV's full-resolution findChessboardCorners takes seconds on some of these views, so it
   is timed on the first TIMED_VIEWS views only; its corners for the accuracy comparison are
   cornerSubPix(11x11) started from the coarse corners (cornerSubPix converges to the same
   point from any start inside its window). findChessboardCornersSB with CALIB_CB_ACCURACY
   is measured on the same views, for its corner precision.
2. Monte Carlo on points (no images): the true corners plus 0.2 px noise, DRAWS draws; the
   spread of fx from both solvers against the Cramér-Rao floor sigma^2 (J^T J)^-1 at the truth;
   once with the 50 views and once with the first SMALL_VIEWS of them.

Run: .venv/bin/python bench/bench_intrinsics.py
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render import render_target
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import canonical_order, detect_chessboard
from calbench.vision.intrinsics import calibrate_intrinsics, cramer_rao_covariance
from calbench.vision.targets import Checkerboard

BOARD = Checkerboard()
TRUTH = CameraModel(
    np.array([[1400.0, 0, 962.0], [0, 1400.0, 597.0], [0, 0, 1]]),
    [-0.25, 0.1, 0.001, -0.0005, 0.0],
    (1920, 1200),
)
VIEWS = 50
TIMED_VIEWS = 5
SMALL_VIEWS = 8
DRAWS = 300
NOISE_PX = 0.2
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
SB_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE


def poses(n: int, rng: np.random.Generator) -> list[np.ndarray]:
    obj = BOARD.object_points()
    w, h = TRUTH.image_size
    out = []
    while len(out) < n:
        rv = np.append(rng.uniform(-0.6, 0.6, 2), rng.uniform(-0.3, 0.3))
        z = rng.uniform(1.3, 2.6)
        T = from_rotvec_t(rv, [rng.uniform(-0.4, 0.4) * z, rng.uniform(-0.25, 0.25) * z, z])
        uv = project_points(TRUTH, obj, T)
        if uv.min() > 40 and uv[:, 0].max() < w - 40 and uv[:, 1].max() < h - 40:
            out.append(T)
    return out


def intrinsics(K: np.ndarray) -> np.ndarray:
    return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])


def median_ms(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * float(np.median(times))


def opencv_calibrate(objs, imgs):
    return cv2.calibrateCamera(
        [o.astype(np.float32) for o in objs], [u.astype(np.float32) for u in imgs],
        TRUTH.image_size, None, None,
    )


def images_part(Ts) -> None:
    rng = np.random.default_rng(1)
    images = [
        render_target(TRUTH, BOARD, T, blur_sigma_px=0.7, noise_std=2.0, rng=rng) for T in Ts
    ]
    truth = [project_points(TRUTH, BOARD.object_points(), T) for T in Ts]
    ours, t_ours = [], []
    for img in images:
        t = time.perf_counter()
        d = detect_chessboard(img, BOARD)
        t_ours.append(time.perf_counter() - t)
        assert d.found, d.reason
        ours.append(d.corners)
    t_cv = []
    for img in images[:TIMED_VIEWS]:
        t = time.perf_counter()
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        ok, c = cv2.findChessboardCorners(gray, (BOARD.cols, BOARD.rows))
        if ok:
            cv2.cornerSubPix(gray, c, (11, 11), (-1, -1), SUBPIX)
        t_cv.append(time.perf_counter() - t)
    t_sb, err_sb = [], []
    for img, true in zip(images[:TIMED_VIEWS], truth, strict=False):
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        t = time.perf_counter()
        ok, c = cv2.findChessboardCornersSB(gray, (BOARD.cols, BOARD.rows), flags=SB_FLAGS)
        t_sb.append(time.perf_counter() - t)
        if ok:
            grid = canonical_order(c.reshape(BOARD.rows, BOARD.cols, 2).astype(np.float64))
            err_sb.append(np.sum((grid - true) ** 2, axis=1))
    cv = []
    for img, c in zip(images, ours, strict=True):
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        start = np.rint(c).astype(np.float32).reshape(-1, 1, 2)
        cv.append(cv2.cornerSubPix(gray, start, (11, 11), (-1, -1), SUBPIX).reshape(-1, 2))

    def corner_rms(found):
        return float(np.sqrt(np.mean([np.sum((a - b) ** 2, axis=1) for a, b in
                                      zip(found, truth, strict=True)])))

    objs = [BOARD.object_points()] * len(Ts)
    ours_result = calibrate_intrinsics(objs, ours, TRUTH.image_size)
    cv_result = opencv_calibrate(objs, cv)
    ms_ours = median_ms(lambda: calibrate_intrinsics(objs, ours, TRUTH.image_size))
    ms_cv = median_ms(lambda: opencv_calibrate(objs, cv))
    err_ours = intrinsics(ours_result.camera.K) - intrinsics(TRUTH.K)
    err_cv = intrinsics(cv_result[1]) - intrinsics(TRUTH.K)
    print(f"== {VIEWS} rendered 1920x1200 views (blur 0.7 px, noise 2 grey levels)")
    print(f"detection  calbench {1000 * np.median(t_ours):7.1f} ms/view (max "
          f"{1000 * np.max(t_ours):.1f})   OpenCV {1000 * np.median(t_cv):8.1f} ms/view "
          f"(median of {TIMED_VIEWS}, max {1000 * np.max(t_cv):.0f})   ratio "
          f"{np.median(t_cv) / np.median(t_ours):.1f}x")
    print(f"corner RMS error vs truth  calbench {corner_rms(ours):.4f} px   OpenCV "
          f"{corner_rms(cv):.4f} px   ratio {corner_rms(cv) / corner_rms(ours):.2f}x")
    rms_sb = float(np.sqrt(np.mean(err_sb))) if err_sb else float("nan")
    print(f"findChessboardCornersSB + CALIB_CB_ACCURACY (first {TIMED_VIEWS} views): "
          f"{1000 * np.median(t_sb):.0f} ms/view, found {len(err_sb)}, corner RMS error "
          f"{rms_sb:.4f} px")
    print(f"solve      calbench {ms_ours:7.1f} ms ({ours_result.distortion_model})   OpenCV "
          f"{ms_cv:7.1f} ms   ratio OpenCV/calbench {ms_cv / ms_ours:.2f}")
    print("errors vs truth (fx, fy, cx, cy) px:")
    print(f"  calbench {np.array2string(err_ours, precision=3)}  RMS reprojection "
          f"{ours_result.rms_px:.4f} px   std fx {ours_result.std['fx']:.3f}")
    print(f"  OpenCV   {np.array2string(err_cv, precision=3)}  RMS reprojection "
          f"{cv_result[0]:.4f} px")
    print(f"  |focal error| ratio OpenCV/calbench "
          f"{np.linalg.norm(err_cv[:2]) / np.linalg.norm(err_ours[:2]):.2f}, "
          f"|principal point error| ratio "
          f"{np.linalg.norm(err_cv[2:]) / np.linalg.norm(err_ours[2:]):.2f}")


def monte_carlo_part(Ts, draws: int = DRAWS) -> None:
    rng = np.random.default_rng(2)
    obj = BOARD.object_points()
    objs = [obj] * len(Ts)
    clean = [project_points(TRUTH, obj, T) for T in Ts]
    ours, cv, models, t_ours, t_cv, reported = [], [], [], [], [], []
    for _ in range(draws):
        imgs = [u + rng.normal(0, NOISE_PX, u.shape) for u in clean]
        t = time.perf_counter()
        r = calibrate_intrinsics(objs, imgs, TRUTH.image_size)
        t_ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        K = opencv_calibrate(objs, imgs)[1]
        t_cv.append(time.perf_counter() - t)
        ours.append(intrinsics(r.camera.K))
        cv.append(intrinsics(K))
        models.append(r.distortion_model)
        reported.append(r.std["fx"])
    floor4 = np.sqrt(np.diag(cramer_rao_covariance(
        TRUTH, Ts, objs, distortion="k1k2p1p2", pixel_std=NOISE_PX))[:4])
    floor5 = np.sqrt(np.diag(cramer_rao_covariance(
        TRUTH, Ts, objs, distortion="k1k2p1p2k3", pixel_std=NOISE_PX))[:4])
    ours, cv = np.array(ours), np.array(cv)
    truth = intrinsics(TRUTH.K)
    s_ours, s_cv = ours.std(axis=0, ddof=1), cv.std(axis=0, ddof=1)
    rmse_ours = np.sqrt(np.mean((ours - truth) ** 2, axis=0))
    rmse_cv = np.sqrt(np.mean((cv - truth) ** 2, axis=0))
    chosen = {m: models.count(m) for m in sorted(set(models))}
    print(f"== Monte Carlo on points: {len(Ts)} views, {NOISE_PX} px noise, {draws} draws "
          f"(std of a std estimate ~{100 / np.sqrt(2 * (draws - 1)):.0f} %)")
    print(f"floor std (fx, fy, cx, cy): 4 coefficients {np.array2string(floor4, precision=3)}, "
          f"5 coefficients {np.array2string(floor5, precision=3)}")
    print(f"calbench spread {np.array2string(s_ours, precision=3)}  fx spread / floor(4) "
          f"{s_ours[0] / floor4[0]:.3f}, / floor(5) {s_ours[0] / floor5[0]:.3f}; models {chosen}")
    print(f"calbench reported std(fx), mean over draws / floor(4): "
          f"{np.mean(reported) / floor4[0]:.3f}")
    print(f"OpenCV   spread {np.array2string(s_cv, precision=3)}  fx spread / floor(5) "
          f"{s_cv[0] / floor5[0]:.3f}")
    print(f"RMSE vs truth  calbench {np.array2string(rmse_ours, precision=3)}   OpenCV "
          f"{np.array2string(rmse_cv, precision=3)}   ratio OpenCV/calbench "
          f"{np.array2string(rmse_cv / rmse_ours, precision=3)}")
    print(f"solve time median  calbench {1000 * np.median(t_ours):.1f} ms   OpenCV "
          f"{1000 * np.median(t_cv):.1f} ms   ratio OpenCV/calbench "
          f"{np.median(t_cv) / np.median(t_ours):.2f}")


def main() -> None:
    Ts = poses(VIEWS, np.random.default_rng(0))
    images_part(Ts)
    monte_carlo_part(Ts)
    # A small view set, where freeing k3 for a lens without it costs accuracy (ANCHORS).
    monte_carlo_part(Ts[:SMALL_VIEWS])


if __name__ == "__main__":
    main()
