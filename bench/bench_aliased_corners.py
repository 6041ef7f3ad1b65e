"""Chessboard corners on aliased and on well-sampled renders, against OpenCV's two pipelines.

Views rendered by hardware/sim/render.py through a strongly barrel-distorted camera (k1 -0.35,
k2 0.12), the 9x6 board tilted up to 40 degrees, blur 0.7 px and 2 grey levels of noise.
"aliased": point_samples 2 (each pixel the mean of 2x2 point samples of the sharp pattern, as
a sensor without an optical low-pass filter sees it); "sampled": the renderer's box filter
(exact pixel coverage of the edges, corners from 3x3 sub-pixels). Resolutions 640x480, 1280x960 and
1920x1200. For each case and each pipeline: the corner RMS error against the projected truth,
and the K error (RMS over fx, fy, cx, cy against the truth, px) of the calibration from its
corners:

- calbench: vision.detect.detect_chessboard + vision.intrinsics.calibrate_intrinsics
  (distortion "auto"), as `calbench calibrate intrinsics` runs them;
- OpenCV classic: findChessboardCorners + cornerSubPix(11x11) + calibrateCamera (default
  flags). findChessboardCorners itself takes seconds at full resolution on some views, so
  cornerSubPix starts from calbench's corners rounded to the pixel (it converges to the same
  point from anywhere inside its window);
- OpenCV SB: findChessboardCornersSB(CALIB_CB_ACCURACY | CALIB_CB_NORMALIZE_IMAGE) +
  calibrateCamera.

Also: "calbench corners, OpenCV solve" (the corners alone compared, under OpenCV's solver),
and detection time per view (median). The ratio printed is calbench's K error over the better
OpenCV pipeline's (the issue's bar: at most 1.1).

The real sets of ../shared/data (opencv-stereo-chessboard-9x6 left and right, 640x480, and
learning-opencv-chessboard-12x12, 1600x1200) have no truth: there the three corner sets (the
OpenCV classic one found by findChessboardCorners itself, as the sets' references do) are each
solved by calibrate_intrinsics with the same model (k1k2p1p2k3), and the K error is the K std
that solve reports (RMS over fx, fy, cx, cy; the Cramér-Rao form, proportional to the residual
RMS for the same views), over the views all three found.

Run: .venv/bin/python bench/bench_aliased_corners.py [--views N] [--cases aliased-1280,...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render import render_target
from calbench.io.images import read_image
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.detect import canonical_order, detect_chessboard
from calbench.vision.intrinsics import calibrate_intrinsics
from calbench.vision.targets import Checkerboard

BOARD = Checkerboard()  # 9x6 inner corners, 80 mm squares
SIZES = {"640": (640, 480), "1280": (1280, 960), "1920": (1920, 1200)}
POINT_SAMPLES = {"aliased": 2, "sampled": 0}
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
SB_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
MAX_TILT = np.radians(40.0)


def camera(size: tuple[int, int]) -> CameraModel:
    w, h = size
    f = 0.75 * w
    return CameraModel(np.array([[f, 0, w / 2 + 0.013 * w], [0, f, h / 2 - 0.011 * h], [0, 0, 1]]),
                       [-0.35, 0.12, 0.0008, -0.0004, 0.0], size)  # fmt: skip


def poses(cam: CameraModel, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Board poses up to MAX_TILT from fronto-parallel, the board inside the image."""
    obj = BOARD.object_points()
    w, h = cam.image_size
    out: list[np.ndarray] = []
    while len(out) < n:
        axis = rng.normal(size=2)
        tilt = np.append(axis / np.linalg.norm(axis) * rng.uniform(0.2, 1.0) * MAX_TILT, 0.0)
        spin = np.array([0.0, 0.0, rng.uniform(-0.4, 0.4)])
        R = cv2.Rodrigues(tilt)[0] @ cv2.Rodrigues(spin)[0]
        z = rng.uniform(0.9, 1.6)
        t = np.array([rng.uniform(-0.35, 0.35) * z, rng.uniform(-0.25, 0.25) * z, z])
        T = from_rotvec_t(cv2.Rodrigues(R)[0].ravel(), t - R @ BOARD.object_points().mean(axis=0))
        uv = project_points(cam, obj, T)
        m = 0.05 * w
        if uv.min() > m and uv[:, 0].max() < w - m and uv[:, 1].max() < h - m:
            out.append(T)
    return out


def k_error(K: np.ndarray, truth: np.ndarray) -> float:
    d = np.array([K[0, 0] - truth[0, 0], K[1, 1] - truth[1, 1], K[0, 2] - truth[0, 2],
                  K[1, 2] - truth[1, 2]])  # fmt: skip
    return float(np.sqrt(np.mean(d**2)))


def opencv_solve(corners: list[np.ndarray], size: tuple[int, int]) -> np.ndarray:
    objs = [BOARD.object_points().astype(np.float32)] * len(corners)
    return cv2.calibrateCamera(objs, [c.astype(np.float32) for c in corners], size, None,
                               None)[1]  # fmt: skip


def run_case(kind: str, res: str, views: int, seed: int) -> dict:
    cam = camera(SIZES[res])
    rng = np.random.default_rng(seed)
    Ts = poses(cam, views, rng)
    images = [render_target(cam, BOARD, T, point_samples=POINT_SAMPLES[kind], blur_sigma_px=0.7,
                            noise_std=2.0, rng=rng) for T in Ts]  # fmt: skip
    truth = [project_points(cam, BOARD.object_points(), T) for T in Ts]
    ours, cv, sb, t_ours = [], [], [], []
    for img in images:
        t = time.perf_counter()
        d = detect_chessboard(img, BOARD)
        t_ours.append(time.perf_counter() - t)
        assert d.found and d.corners is not None, d.reason
        ours.append(d.corners)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        start = np.rint(d.corners).astype(np.float32).reshape(-1, 1, 2)
        cv.append(cv2.cornerSubPix(gray, start, (11, 11), (-1, -1), SUBPIX).reshape(-1, 2)
                  .astype(np.float64))  # fmt: skip
        ok, c = cv2.findChessboardCornersSB(gray, (BOARD.cols, BOARD.rows), flags=SB_FLAGS)
        assert ok
        sb.append(canonical_order(c.reshape(BOARD.rows, BOARD.cols, 2).astype(np.float64)))

    def corner_rms(found):
        return float(np.sqrt(np.mean([np.sum((a - b) ** 2, axis=1)
                                      for a, b in zip(found, truth, strict=True)])))  # fmt: skip

    objs = [BOARD.object_points()] * len(Ts)
    K_ours = calibrate_intrinsics(objs, ours, cam.image_size).camera.K
    return {
        "corner": {"calbench": corner_rms(ours), "classic": corner_rms(cv), "sb": corner_rms(sb)},
        "K": {"calbench": k_error(K_ours, cam.K),
              "classic": k_error(opencv_solve(cv, cam.image_size), cam.K),
              "sb": k_error(opencv_solve(sb, cam.image_size), cam.K),
              "calbench corners, OpenCV solve": k_error(opencv_solve(ours, cam.image_size),
                                                        cam.K)},  # fmt: skip
        "ms": 1000 * float(np.median(t_ours)),
    }


REAL = {"stereo-9x6-left": ("opencv-stereo-chessboard-9x6", "left*.jpg", Checkerboard(9, 6, 1.0)),
        "stereo-9x6-right": ("opencv-stereo-chessboard-9x6", "right*.jpg",
                             Checkerboard(9, 6, 1.0)),
        "learning-12x12": ("learning-opencv-chessboard-12x12", "*.jpg",
                           Checkerboard(12, 12, 1.0))}  # fmt: skip


def real_case(name: str, shared: Path) -> dict:
    folder, pattern, board = REAL[name]
    size = (board.cols, board.rows)
    sets: dict[str, list[np.ndarray]] = {"calbench": [], "classic": [], "sb": []}
    t_ours, image_size = [], (0, 0)
    for path in sorted((shared / folder).glob(pattern)):
        img = read_image(path)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        image_size = (gray.shape[1], gray.shape[0])
        t = time.perf_counter()
        d = detect_chessboard(img, board)
        t_ours.append(time.perf_counter() - t)
        ok_c, c = cv2.findChessboardCorners(
            gray, size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        ok_s, s = cv2.findChessboardCornersSB(gray, size, flags=SB_FLAGS)
        if not (d.found and ok_c and ok_s):
            continue
        c = cv2.cornerSubPix(gray, c, (11, 11), (-1, -1), SUBPIX)
        sets["calbench"].append(d.corners)
        for key, got in (("classic", c), ("sb", s)):
            grid = got.reshape(board.rows, board.cols, 2).astype(np.float64)
            sets[key].append(canonical_order(grid))
    objs = [board.object_points()] * len(sets["calbench"])
    out: dict = {"n": len(objs), "ms": 1000 * float(np.median(t_ours)), "rms": {}, "K": {}}
    for key, corners in sets.items():
        r = calibrate_intrinsics(objs, corners, image_size, distortion="k1k2p1p2k3")
        out["rms"][key] = r.rms_px
        out["K"][key] = float(np.sqrt(np.mean([r.std[k] ** 2 for k in ("fx", "fy", "cx", "cy")])))
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--cases", default="aliased-640,aliased-1280,aliased-1920,sampled-640,"
                                            "sampled-1280,sampled-1920")  # fmt: skip
    parser.add_argument("--real", action=argparse.BooleanOptionalAction, default=True)
    args = parser.parse_args()
    print(f"{args.views} views per case; K error = RMS of (fx, fy, cx, cy) errors, px; "
          "corner = RMS corner error, px")
    print(f"{'case':<14}{'seed':>5}  {'corner calbench/classic/SB':>28}  "
          f"{'K calbench/classic/SB/ours+cv':>34}  {'ratio':>6}  {'ms/view':>7}")
    worst = 0.0
    for case in filter(None, args.cases.split(",")):
        kind, res = case.split("-")
        for seed in range(args.seeds):
            r = run_case(kind, res, args.views, seed)
            c, k = r["corner"], r["K"]
            ratio = k["calbench"] / min(k["classic"], k["sb"])
            worst = max(worst, ratio)
            print(f"{case:<14}{seed:>5}  {c['calbench']:8.4f} {c['classic']:8.4f} "
                  f"{c['sb']:8.4f}    {k['calbench']:7.3f} {k['classic']:7.3f} {k['sb']:7.3f} "
                  f"{k['calbench corners, OpenCV solve']:7.3f}  {ratio:6.2f}  {r['ms']:7.1f}",
                  flush=True)
    if args.real:
        shared = Path(__file__).resolve().parents[2] / "shared" / "data"
        print("real sets (no truth): K error = reported K std, same solver (k1k2p1p2k3); "
              "rms = reprojection RMS, px")
        for name in REAL:
            r = real_case(name, shared)
            k, rms = r["K"], r["rms"]
            ratio = k["calbench"] / min(k["classic"], k["sb"])
            worst = max(worst, ratio)
            print(f"{name:<18} n {r['n']:>2}  rms {rms['calbench']:.4f} {rms['classic']:.4f} "
                  f"{rms['sb']:.4f}   K std {k['calbench']:.3f} {k['classic']:.3f} "
                  f"{k['sb']:.3f}   ratio {ratio:.2f}   {r['ms']:.1f} ms/view", flush=True)
    print(f"worst K error ratio calbench / better OpenCV: {worst:.2f}")


if __name__ == "__main__":
    main()
