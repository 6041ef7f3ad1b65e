"""The boards people own (ChArUco, circle grids, checkerboard): detection time and K error of
calbench's pipeline against OpenCV's own, and the dot-centroid correction's effect.

For each board and each camera (640x480, f 520 px; 1920x1200, f 1400 px; both with barrel
distortion), VIEWS views are rendered through the true camera (hardware/sim/render_boards.py,
blur 0.5 px, noise 1 grey level; for ChArUco PARTIAL more views slid half off the image).
calbench: `detect_board` + `calibrate_camera_views` (the dot-centroid correction for circle
grids, with the board's dot radius). OpenCV: `vision.detect.opencv_detect` (CharucoDetector +
matchImagePoints; findCirclesGrid with its default blob detector; findChessboardCorners +
cornerSubPix 11x11) + calibrateCamera (default flags), on the same images in the same run.
Reported per board: ms per view of each detector (median), views found, the K error
(fx, fy, cx, cy minus the truth, px) of each pipeline, and for circle grids calbench's K error
without the correction (dot radius 0).

Run: .venv/bin/python bench/bench_boards.py [--quick]   (--quick: 640x480 only)

Measured (2 shared cores, opencv-python-headless 5.1.0), see the table the run prints:
ms per view (calbench / OpenCV), views found of 12 (16 for ChArUco: 4 partial), |K error| px
(calbench / OpenCV), and for circle grids calbench's |K error| without the correction:

    board            camera     detect ms      found    |dK| calbench  OpenCV   uncorrected
    charuco 5x7      640x480    15.9 / 12.2    16 / 16      0.94        0.92       -
    acircles 4x11    640x480    38.2 / 17.7    12 / 11      0.066       0.123     0.067
    circles 7x6      640x480    40.8 / 17.5    12 / 12      0.100       0.145     0.147
    chessboard 7x5   640x480    19.0 /  9.4    12 / 12      0.177       0.455      -
    charuco 5x7      1920x1200  42.0 / 94.8    16 / 16      0.711       0.705      -
    acircles 4x11    1920x1200  331  / 82.0    12 / 10      0.020       0.042     0.065
    circles 7x6      1920x1200  95.5 / 30.6    12 / 12      0.037       0.250     0.192
    chessboard 7x5   1920x1200  25.1 / 28.2    12 / 12      0.247       0.639      -

ChArUco: both pipelines run the same CharucoDetector, so their K agree (within the predicted
std, 0.4-0.8 px); calbench's detector is built once per board (OpenCV's line here builds it per
view, hence its 95 ms at 1920x1200). Circle grids: calbench's intensity-weighted centres and the
centroid correction give 1.5-7x smaller K errors than findCirclesGrid's blob centres; the
correction alone matters at 1920x1200, where the dots are large in the image (0.19 -> 0.04 px
for the symmetric grid, 0.065 -> 0.020 px asymmetric) and hardly at 640x480. OpenCV's default
blob detector misses 1920x1200 asymmetric grids with large dots (10/12), which calbench finds with
its second detector, at 4x the time (331 ms). Detection is 2-3x slower than OpenCV's for circle
grids (the re-measured centres and the labelling checks).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from calbench.hardware.sim.render_boards import partial_view, render_views
from calbench.hardware.sim.views import board_views
from calbench.vision.camera import CameraModel
from calbench.vision.detect import detect_board, opencv_calibrate, opencv_detect
from calbench.vision.stereo import calibrate_camera_views
from calbench.vision.targets import CharucoTarget, Checkerboard, CircleGrid, dot_radius

CAMERAS = {
    "640x480": (CameraModel(np.array([[520.0, 0, 322.0], [0, 518.0, 236.0], [0, 0, 1]]),
                            np.array([-0.25, 0.08, 0.0005, -0.0003, 0.0]), (640, 480)),
                (0.35, 0.6)),
    "1920x1200": (CameraModel(np.array([[1400.0, 0, 962.0], [0, 1400.0, 597.0], [0, 0, 1]]),
                              np.array([-0.25, 0.1, 0.001, -0.0005, 0.0]), (1920, 1200)),
                  (0.45, 0.8)),
}  # fmt: skip
BOARDS = {
    "charuco 5x7": CharucoTarget(5, 7, 0.04, 0.02, "DICT_6X6_250"),
    "acircles 4x11": CircleGrid(4, 11, 0.02, asymmetric=True),
    "circles 7x6": CircleGrid(7, 6, 0.03, asymmetric=False),
    "chessboard 7x5": Checkerboard(7, 5, 0.03),
}
VIEWS = 12
PARTIAL = 4


def k_error(K: np.ndarray, truth: CameraModel) -> np.ndarray:
    """(fx, fy, cx, cy) - truth, px."""
    idx = ([0, 1, 0, 1], [0, 1, 2, 2])
    return K[idx] - truth.K[idx]


def timed(f, images):
    out, ms = [], []
    for im in images:
        t = time.perf_counter()
        out.append(f(im))
        ms.append(1000 * (time.perf_counter() - t))
    return out, float(np.median(ms))


def run_board(name: str, board, camera: CameraModel, distance) -> list[str]:
    rng = np.random.default_rng(7)
    poses = board_views(camera, board, VIEWS, rng, distance=distance, margin_px=40)
    if isinstance(board, CharucoTarget):
        poses += [partial_view(poses[k], board, 0.6, np.pi / 2 * k) for k in range(1, 1 + PARTIAL)]
    images = render_views(camera, board, poses, noise_std=1.0, blur_sigma_px=0.5, seed=8)
    ours, ms_ours = timed(lambda im: detect_board(im, board), images)
    theirs, ms_cv = timed(lambda im: opencv_detect(im, board), images)
    size = camera.image_size
    cal = calibrate_camera_views([d.points() for d in ours], size, dot_radius=dot_radius(board))
    _, K_cv, _, n_cv = opencv_calibrate(theirs, size)
    e_ours, e_cv = k_error(cal.result.camera.K, camera), k_error(K_cv, camera)
    std = np.array([cal.result.std[k] for k in ("fx", "fy", "cx", "cy")])
    fmt = lambda e: "(" + ", ".join(f"{x:+.3f}" for x in e) + ")"  # noqa: E731
    lines = [
        f"{name:15s} {size[0]}x{size[1]}: detect {ms_ours:6.1f} ms/view (OpenCV {ms_cv:6.1f}); "
        f"found {len(cal.found)}/{len(images)} (OpenCV {n_cv}); used {len(cal.result.used)}",
        f"    K error calbench {fmt(e_ours)}  |e| {np.linalg.norm(e_ours):.3f} px; OpenCV "
        f"{fmt(e_cv)}  |e| {np.linalg.norm(e_cv):.3f} px; calbench std {fmt(std)}",
    ]
    if dot_radius(board) > 0:
        raw = calibrate_camera_views([d.points() for d in ours], size, dot_radius=0.0)
        e_raw = k_error(raw.result.camera.K, camera)
        lines.append(f"    without the centroid correction {fmt(e_raw)}  |e| "
                     f"{np.linalg.norm(e_raw):.3f} px")  # fmt: skip
    return lines


def main() -> None:
    cams = ["640x480"] if "--quick" in sys.argv else list(CAMERAS)
    for cam_name in cams:
        camera, distance = CAMERAS[cam_name]
        for name, board in BOARDS.items():
            for line in run_board(name, board, camera, distance):
                print(line, flush=True)


if __name__ == "__main__":
    main()
