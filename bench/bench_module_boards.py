"""Time one view of the simulated module's intrinsics sequence for each board a module can be
set to, against the seed's checkerboard in the same run.

A view is what the workbench's automatic sequence does per capture on the simulator: the
fixture presents the board (`SimFixture.present_view`), the rig renders both cameras (the
checkerboard through the exact-coverage `render_target`, ChArUco and circle grids through the
printed layout's texture, `render_board`), and the capture's detections are made
(`workflow.capture.detection_summary`: detection and the lean's PnP in both images). The
harvester preset's 640x400 cameras, 12 views per board (every third ChArUco view partial);
median and best per view, with the load average, since the machine is shared.

Run: PYTHONPATH=backend .venv/bin/python bench/bench_module_boards.py
"""

from __future__ import annotations

import os
import time

import numpy as np

from calbench.hardware.sim import get_module
from calbench.hardware.sim.fixture import SimFixture
from calbench.vision.targets import CharucoTarget, Checkerboard, CircleGrid
from calbench.workflow.capture import detection_summary

BOARDS = {
    "checkerboard 9x6 80 mm (baseline)": Checkerboard(),
    "charuco 8x6 70 mm DICT_4X4_50": CharucoTarget(8, 6, 0.07, 0.052, "DICT_4X4_50"),
    "acircles 7x5 50 mm": CircleGrid(7, 5, 0.05, asymmetric=True),
    "circles 9x6 50 mm": CircleGrid(9, 6, 0.05, asymmetric=False),
}
VIEWS = 12


def time_views(board) -> tuple[np.ndarray, int]:
    """Seconds per view (VIEWS,) and how many images found the board."""
    module = get_module("harvester", 3, "m1")
    fixture = SimFixture(module, 3)
    fixture.mount(board, height=module.plate.h_ref)
    fixture.present_view(0, 30)  # the views' placement and the texture, before timing
    module.rig.capture()
    times, found = [], 0
    for k in range(VIEWS):
        t0 = time.perf_counter()
        fixture.present_view(k, 30)
        summary = detection_summary(module.rig.capture(), board)
        times.append(time.perf_counter() - t0)
        found += summary["left"]["found"] + summary["right"]["found"]
    return np.array(times), found


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.2f}; {VIEWS} views per board, 640x400 stereo")
    base = None
    for name, board in BOARDS.items():
        times, found = time_views(board)
        med = float(np.median(times))
        base = base or med
        print(f"{name:36s} median {med * 1e3:6.0f} ms  best {times.min() * 1e3:6.0f} ms  "
              f"x{med / base:4.2f} of the checkerboard  found in {found}/{2 * VIEWS} images")


if __name__ == "__main__":
    main()
