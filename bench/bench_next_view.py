"""Next best view (vision/intrinsics/next_view.py) against random views: how many views chosen
by following the hint reach the projection uncertainty of 20 random views.

The 1920x1200 camera and 9x6, 80 mm board of bench_intrinsics.py. Random views are
`candidate_poses` draws (the board anywhere in view, tilts to 45 degrees), the kind a
technician without a hint gives. Figure: the RMS over the image of the predicted projection
std (Cramér-Rao, k1k2p1p2k3, 1 px noise; the module docstring's), at the truth. The floor is
its median over DRAWS sets of 20 random views; each hinted run starts from 3 random views and
adds the hint's pose (the camera estimate is the truth here: the hint's own quality, not an
estimate's) until it is at or below the floor. Predicted, not calibrated.

Run: .venv/bin/python bench/bench_next_view.py
"""

from __future__ import annotations

import time

import numpy as np

from calbench.vision.camera import CameraModel
from calbench.vision.intrinsics import (
    candidate_poses,
    cramer_rao_covariance,
    next_best_view,
    projection_std,
)
from calbench.vision.targets import Checkerboard

BOARD = Checkerboard()
TRUTH = CameraModel(np.array([[1400.0, 0, 962.0], [0, 1400.0, 597.0], [0, 0, 1]]),
                    [-0.25, 0.1, 0.001, -0.0005, 0.0], (1920, 1200))  # fmt: skip
DISTANCE = 1.9
DRAWS = 10
START = 3
FLOOR_VIEWS = 20


def figure(Ts: list[np.ndarray]) -> float:
    obj = BOARD.object_points()
    C = cramer_rao_covariance(TRUTH, Ts, [obj] * len(Ts))
    return float(np.sqrt(np.mean(projection_std(TRUTH, C, DISTANCE) ** 2)))


def main() -> None:
    obj = BOARD.object_points()
    floors = [figure(candidate_poses(TRUTH, obj, DISTANCE, FLOOR_VIEWS,
                                     np.random.default_rng(100 + d))) for d in range(DRAWS)]
    floor = float(np.median(floors))
    print(f"floor: {FLOOR_VIEWS} random views, RMS projection std {floor:.4f} px at 1 px noise "
          f"(median of {DRAWS}; spread {min(floors):.4f}-{max(floors):.4f})")
    needed, t_hint = [], []
    for d in range(DRAWS):
        Ts = candidate_poses(TRUTH, obj, DISTANCE, START, np.random.default_rng(200 + d))
        while figure(Ts) > floor and len(Ts) < 40:
            t = time.perf_counter()
            hint = next_best_view(TRUTH, Ts, obj, seed=len(Ts) + 1000 * d)
            t_hint.append(time.perf_counter() - t)
            Ts.append(hint.T_c_g)
        needed.append(len(Ts))
    rand = []
    for d in range(DRAWS):
        Ts = candidate_poses(TRUTH, obj, DISTANCE, 60, np.random.default_rng(300 + d))
        n = next((k for k in range(START, 61) if figure(Ts[:k]) <= floor), 61)
        rand.append(n)
    print(f"views to reach it, median over {DRAWS} runs from {START} random views: following "
          f"the hint {np.median(needed):.0f} (range {min(needed)}-{max(needed)}), random views "
          f"{np.median(rand):.0f} (range {min(rand)}-{max(rand)}); ratio random / hinted "
          f"{np.median(rand) / np.median(needed):.2f}")
    print(f"hint time: median {1000 * np.median(t_hint):.0f} ms (300 candidates)")


if __name__ == "__main__":
    main()
