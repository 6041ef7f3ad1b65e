"""The next-view hint measured by calibrating (issue 10, point 4): on the simulated kiwifruit
module, through the workflow (a full session's intrinsics step, the step's hint, captures
rendered and detected), views chosen by following the hint against random views.

Per draw d (DRAWS seeded draws): a random set of FLOOR_VIEWS board poses (`candidate_poses`
at the fixture's working distance, the board's printed corners inside the left image: what a
technician without a hint gives) presented by the fixture (`present_board`) and captured; a
hinted run starts from the first START views of another random draw and then presents, view
by view, the pose of the left camera's hint (GET .../steps/intrinsics/hint: a quick fit of the
views so far, then `next_best_view`). After each capture the left camera is calibrated
(`calibrate_intrinsics`, k1k2p1p2k3, on the stored detections) and compared with the
simulator's truth: the focal/principal-point error (RMS over fx, fy, cx, cy, px), its
reported std (the same RMS of the fit's std), and the measured projection error over the
image (the RMS over an 8x6 grid of pixels of where the fitted camera projects the true ray's
point at the working distance; the measured counterpart of the predicted projection std).

Also the predicted projection std (Cramér-Rao at the truth and the fit's poses, 1 px noise:
what the hint minimises). Per figure, the median over draws at each view count (one draw's
measured error crosses any line by chance); the floor is the random curve's value at 20
views. Reported: the view count at which the hinted curve first reaches the floor, the same
for the random curve (20 by definition, or fewer), their ratio, the count from which the
hinted curve stays there; the figures of 10 hinted
against 10 random views; the hint's time per call (quick fit and search) against a capture's
(render both images, detect, store), the baseline the technician waits for anyway.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_hint_calibrated.py

Measured here (2 shared cores, loaded by three other engineers' runs, 2026-12-16; 6 draws,
640x400 images, corners found to about 0.02 px): the predicted projection std of 20 random
views (3.03 px at 1 px noise) is reached with 10 hinted views (2.0x fewer; at 10 views 2.99
against 5.18, 1.73x); the measured projection error (floor 0.049 px) first with 4 hinted
views and for good from 14 (random: 20); the reported K std (floor 0.031 px) from 16 (1.25x
fewer; at 10 views 0.038 against 0.049 px); the measured focal/principal-point error (floor
0.0245 px) touches the floor at 4-6 hinted views but levels off at 0.027-0.029 px, above it
(random reaches it at 19; at 10 views 0.028 against 0.036 px, 1.27x). One hinted view in 102
was not detected. The hint took 572 ms per call (median, 321-1818 ms) against 76 ms for a
capture (ratio 7.5).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from fastapi.testclient import TestClient

from calbench.api.app import create_app
from calbench.settings import Settings
from calbench.store import sessions as session_repo
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.intrinsics import (
    calibrate_intrinsics,
    candidate_poses,
    cramer_rao_covariance,
    projection_std,
)
from calbench.workflow import capture, sessions, view_hint
from calbench.workflow.targets import default_target

DRAWS = 6
START = 3
FLOOR_VIEWS = 20
MAX_VIEWS = 20
COMPARE = 10
BOARD = default_target("checkerboard")


def projection_error(est: CameraModel, truth: CameraModel, distance: float) -> float:
    """RMS px over an 8x6 grid: the true ray of each pixel, cut at `distance`, through est."""
    w, h = truth.image_size
    u, v = np.meshgrid((np.arange(8) + 0.5) * w / 8, (np.arange(6) + 0.5) * h / 6)
    px = np.stack([u.ravel(), v.ravel()], axis=1)
    xy = cv2.undistortPoints(px.reshape(-1, 1, 2), truth.K, truth.dist).reshape(-1, 2)
    uv = project_points(est, np.column_stack([xy, np.ones(len(xy))]) * distance)
    return float(np.sqrt(np.mean(np.sum((uv - px) ** 2, axis=1))))


class Run:
    """One session's intrinsics step on the simulated module m1."""

    def __init__(self, state, truth: CameraModel, distance: float) -> None:
        self.state, self.truth, self.distance = state, truth, distance
        self.rig = state.rig("m1")
        with state.db() as db:
            cal = sessions.start_session(db, module_id="m1", kind="full", user="bench")
            self.sid = cal.id
        self.rig.fixture.mount("checkerboard", height=self.rig.plate.h_ref)
        self.hint_s: list[float] = []
        self.capture_s: list[float] = []
        self.missed: list[str] = []

    def present(self, T_l_g: np.ndarray) -> None:
        self.rig.fixture.present_board(T_l_g, camera="left")
        t = time.perf_counter()
        with self.state.db() as db:
            c = capture.capture_now(db, self.state.blobs, self.rig, self.sid, "intrinsics")
            self.capture_s.append(time.perf_counter() - t)
            if not c.meta["detections"]["left"]["found"]:
                self.missed.append(f"view {c.seq}")

    def hint(self) -> np.ndarray | None:
        t = time.perf_counter()
        with self.state.db() as db:
            got = view_hint.step_hint(db, self.sid, "intrinsics", "left")
        self.hint_s.append(time.perf_counter() - t)
        return None if got["hint"] is None else np.asarray(got["hint"]["T_c_g"])

    def figures(self) -> tuple[float, float, float, float, int]:
        """(K error, reported K std, measured projection error, predicted projection std at 1
        px, views used) of the left camera calibrated from the captures so far."""
        with self.state.db() as db:
            caps = session_repo.list_captures(db, session_id=self.sid, step_name="intrinsics")
        uv = [np.asarray(c.meta["detections"]["left"]["points"]) for c in caps
              if c.meta["detections"]["left"]["found"]]  # fmt: skip
        fit = calibrate_intrinsics([BOARD.object_points()] * len(uv), uv, self.truth.image_size,
                                   distortion="k1k2p1p2k3")  # fmt: skip
        K, Kt = fit.camera.K, self.truth.K
        err = np.array([K[0, 0] - Kt[0, 0], K[1, 1] - Kt[1, 1], K[0, 2] - Kt[0, 2],
                        K[1, 2] - Kt[1, 2]])  # fmt: skip
        std = np.array([float(fit.std[k]) for k in ("fx", "fy", "cx", "cy")])  # type: ignore[arg-type]
        obj = BOARD.object_points()
        C = cramer_rao_covariance(self.truth, fit.T_c_g, [obj] * len(fit.T_c_g))
        predicted = float(np.sqrt(np.mean(projection_std(self.truth, C, self.distance) ** 2)))
        return (float(np.sqrt(np.mean(err**2))), float(np.sqrt(np.mean(std**2))),
                projection_error(fit.camera, self.truth, self.distance), predicted,
                len(uv))  # fmt: skip


def first_at_or_below(curve: np.ndarray, floor: float) -> int | None:
    """The view count of the first value of `curve` (one per view count from START) at or
    below floor."""
    return next((START + i for i, f in enumerate(curve) if f <= floor), None)


def stays_at_or_below(curve: np.ndarray, floor: float) -> int | None:
    """The view count from which every value of `curve` is at or below floor."""
    above = [i for i, f in enumerate(curve) if f > floor]
    if not above:
        return START
    return None if above[-1] == len(curve) - 1 else START + above[-1] + 1


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    app = create_app(Settings(data_dir=tmp, sim=1, sim_seed=7, viser_port=-1,
                              embedded_workers=0), pages=False)  # fmt: skip
    with TestClient(app):
        state = app.state.calbench
        spec_rig = state.rig("m1").fixture.module.spec.rig
        truth = spec_rig.left
        fill = BOARD.extent[0] * truth.fx / truth.image_size[0]
        distance = 1.4 * fill
        outline = view_hint.board_outline(BOARD)
        obj = BOARD.object_points()
        rand, hinted, hint_s, capture_s = [], [], [], []
        for d in range(DRAWS):
            run = Run(state, truth, distance)
            series = []
            for k, T in enumerate(candidate_poses(truth, obj, distance, FLOOR_VIEWS,
                                                  np.random.default_rng(100 + d),
                                                  outline=outline)):  # fmt: skip
                run.present(T)
                if k + 1 >= START:
                    series.append(run.figures())
            rand.append(series)
            run = Run(state, truth, distance)
            for T in candidate_poses(truth, obj, distance, START, np.random.default_rng(200 + d),
                                     outline=outline):  # fmt: skip
                run.present(T)
            series = [run.figures()]
            while len(series) < MAX_VIEWS - START + 1:
                T = run.hint()
                assert T is not None
                run.present(T)
                series.append(run.figures())
            hinted.append(series)
            hint_s += run.hint_s
            capture_s += run.capture_s
            print(f"draw {d}: random 20 views K err {rand[-1][-1][0]:.3f} px (views found "
                  f"{rand[-1][-1][-1]}); hinted {MAX_VIEWS} views {series[-1][0]:.3f} px (found "
                  f"{series[-1][-1]}; board not found in {', '.join(run.missed) or 'none'}); hint "
                  f"{1e3 * np.median(run.hint_s):.0f} ms median",
                  flush=True)  # fmt: skip
        names = ("K error", "reported K std", "measured projection error",
                 "predicted projection std (1 px)")
        for k, name in enumerate(names):
            # median over draws per view count: one draw's measured error crosses any line
            # by chance
            hint_curve = np.median([[f[k] for f in s] for s in hinted], axis=0)
            rand_curve = np.median([[f[k] for f in s] for s in rand], axis=0)
            floor = float(rand_curve[-1])
            need_h = first_at_or_below(hint_curve, floor)
            need_r = first_at_or_below(rand_curve, floor)
            ratio = need_r / need_h if need_h and need_r else float("nan")
            at = COMPARE - START
            print(f"{name}: floor (20 random views, median of {DRAWS} draws) {floor:.4f} px; "
                  f"median curve reaches it with {need_h or f'>{MAX_VIEWS}'} hinted views "
                  f"against {need_r} random (ratio {ratio:.2f}), stays there from "
                  f"{stays_at_or_below(hint_curve, floor) or f'>{MAX_VIEWS}'} hinted views"
                  f"; at {COMPARE} views hinted {hint_curve[at]:.4f} vs random "
                  f"{rand_curve[at]:.4f} px (ratio {rand_curve[at] / hint_curve[at]:.2f})")
            print("  hinted by views " + " ".join(f"{x:.4f}" for x in hint_curve))
            print("  random by views " + " ".join(f"{x:.4f}" for x in rand_curve))
        print(f"the hint's time per call (quick fit + 300 candidates): median "
              f"{1e3 * np.median(hint_s):.0f} ms (range {1e3 * min(hint_s):.0f}-"
              f"{1e3 * max(hint_s):.0f}); a capture (render, detect, store) "
              f"{1e3 * np.median(capture_s):.0f} ms; ratio "
              f"{np.median(hint_s) / np.median(capture_s):.2f}")


if __name__ == "__main__":
    main()
