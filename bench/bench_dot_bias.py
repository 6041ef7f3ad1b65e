"""Dot-centroid bias in stereo calibration, and its removal (vision/intrinsics/dot_bias.py).

Renders noisy stereo pairs of a dot grid, runs the `calibrate stereo` pipeline (per-camera
intrinsics, then the rig) on the raw detected centroids (the baseline) and on centroids
corrected by `centroid_offsets` (two rounds), each with the intrinsics held fixed or refined
with the rig, and prints the rig's errors against the truth in units of the std it predicts.
Two scenes: the CLI test's (seed 000 board, 8 mm dots at 1.3-1.6 m: offsets of ~0.005 px) and a
close-up one (12 mm dots at 0.45-0.6 m, steep tilts: offsets of tenths of a pixel).

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_dot_bias.py
"""

from __future__ import annotations

import numpy as np

from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.hardware.sim.render import render_stereo_pair
from calbench.vision.camera import CameraModel
from calbench.vision.intrinsics import centroid_offsets
from calbench.vision.stereo import (
    calibrate_camera_views,
    calibrate_stereo,
    stereo_views,
    target_points,
    target_symmetries,
)
from calbench.vision.targets import DotGrid

CAM_L = CameraModel(
    np.array([[560.0, 0, 320], [0, 560.0, 240], [0, 0, 1]]), np.array([-0.1, 0.02, 0, 0, 0]),
    (640, 480),
)  # fmt: skip
CAM_R = CameraModel(
    np.array([[565.0, 0, 324], [0, 564.0, 238], [0, 0, 1]]), np.array([-0.09, 0.015, 0, 0, 0]),
    (640, 480),
)  # fmt: skip
SCENES = {
    "far (CLI test)": dict(
        board=DotGrid(), rig=from_rotvec_t([0.0, -0.03, 0.0], [-0.1, 0.0, 0.0]),
        tilt=0.35, depth=(1.3, 1.6), x=0.05,
    ),
    "close-up": dict(
        board=DotGrid(9, 7, 0.04, 0.012), rig=from_rotvec_t([0.0, -0.03, 0.0], [-0.06, 0, 0]),
        tilt=0.55, depth=(0.45, 0.6), x=0.03,
    ),
}  # fmt: skip
SEEDS = range(5)
VIEWS = 8


def detections(scene: dict, seed: int):
    rng = np.random.default_rng(seed)
    board, rig, tilt = scene["board"], scene["rig"], scene["tilt"]
    found_l, found_r, offsets = [], [], []
    for _ in range(VIEWS):
        rv = [rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt), rng.uniform(-0.2, 0.2)]
        T = from_rotvec_t(rv, [scene["x"], 0.0, rng.uniform(*scene["depth"])])
        left, right = render_stereo_pair(
            CAM_L, CAM_R, invert(rig) @ T, T, board, noise_std=2.0, rng=rng
        )
        found_l.append(target_points(left, board))
        found_r.append(target_points(right, board))
        off = centroid_offsets(CAM_R, T, board.object_points(), board.dot_radius)
        offsets.append(np.linalg.norm(off, axis=1))
    return found_l, found_r, float(np.sqrt(np.mean(np.concatenate(offsets) ** 2)))


def errors(scene: dict, found_l, found_r, radius, refine: bool) -> tuple[float, float]:
    """(translation error / its std, rotation error / its std) of the calibrated rig."""
    cameras, found = [], []
    for dets in (found_l, found_r):
        cal = calibrate_camera_views(dets, CAM_L.image_size, dot_radius=radius)
        cameras.append(cal.result.camera)
        found.append(cal.detections)
    board = scene["board"]
    sv = stereo_views(*found, *cameras, target_symmetries(board.cols, board.rows))
    res = calibrate_stereo(
        sv.object_points, sv.image_points_l, sv.image_points_r, *cameras,
        refine_intrinsics=refine,
    )  # fmt: skip
    rig = scene["rig"]
    e_t = np.linalg.norm(res.T_r_l[:3, 3] - rig[:3, 3]) / np.linalg.norm(res.std["t"])
    e_r = rotation_angle(res.T_r_l[:3, :3].T @ rig[:3, :3]) / res.std["rotation"]
    return float(e_t), float(e_r)


def main() -> None:
    for name, scene in SCENES.items():
        print(f"scene {name}: rig error in units of its predicted std (t / rotation)")
        print("seed  offset rms   raw fixed    corr fixed   raw refined  corr refined")
        for seed in SEEDS:
            found_l, found_r, off_rms = detections(scene, seed)
            cells = [
                "{:5.2f} /{:5.2f}".format(*errors(scene, found_l, found_r, radius, refine))
                for refine in (False, True)
                for radius in (0.0, scene["board"].dot_radius)
            ]
            print(f"{seed:4d}  {off_rms:8.4f} px  " + "  ".join(cells), flush=True)


if __name__ == "__main__":
    main()
