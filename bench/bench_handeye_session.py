"""Hand-eye sessions and the lab test, timed on the simulator (issue 9's benchmarks).

1. The live overlay loop on the simulated Robonaut's 640x480 head (what
   GET /sessions/{sid}/handeye/live.jpg does per frame): the depth map (the simulator's, in
   place of stereo matching), the ball (coarse then fine sphere finder), the two predictions,
   the projections, drawing both panels and JPEG encoding; frames per second and the median
   time per stage. Target: 10 frames/s.
2. The daily calibration's compute time per configuration: finding the ball (per
   configuration) and the offsets fit with Experiment 3's split (per training configuration),
   on 65 configurations, against seed 001's 10 minutes for 65 configurations (about 9 s per
   configuration there, mostly the arm's motion).
3. The lab test's time per fruit on a simulated kiwifruit module (localisation by colour blobs
   and triangulation on a 640x400 pair, planning by the arm's inverse kinematics), against
   seed 002 §3.5's 0.050-0.056 s per fruit of localisation.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_handeye_session.py

Measured here (2 shared cores, loaded by other runs, 2026-12-16): 1. 6.8 frames/s (3.4 when
every frame took the coarse pass): depth 66-109 ms (the simulator's ray caster), ball 54-60 ms
(the fine pass about the solved models' prediction), predictions 1 ms, drawing 12-16 ms,
encoding 2-6 ms: below the 10 frames/s target; the depth map is the stage to cut (on a real
head it is the stereo matcher's). 2. 0.13-0.19 s of compute per configuration (the ball 113-179
ms: the day's encoder shifts put the ball centimetres from its prediction, so the coarse pass
runs; the offsets fit 46-190 ms for all 65) against seed 001's 9.2 s; held-out RMS 27.7 ->
0.32-0.36 mm. 3. localisation 0.6-1.9 ms per fruit (one 640x400 pair shared by six fruit)
against seed 002's 50-56 ms; planning 6.5-8 ms per fruit.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from calbench.api.site_robonaut import robonaut_settings
from calbench.geometry.se3 import transform_points
from calbench.hardware.sim import build_modules, get_module
from calbench.hardware.sim.lab_fruit import SimLabFixture
from calbench.hardware.sim.sphere_rig import SimSphereFixture
from calbench.io.robot_format import robot_to_dict
from calbench.solve.closed_loop import train_and_hold_out
from calbench.vision.locate import locate_fruit
from calbench.vision.stereo import StereoRig
from calbench.viz.overlay import draw_overlay
from calbench.workflow.handeye_gather import Models, head_of, measure_view, overlay_numbers
from calbench.workflow.handeye_solve import dataset_of
from calbench.workflow.labtest_run import KIWIFRUIT_HSV

SEED = 11


def _median_ms(values: list[float]) -> float:
    return 1e3 * float(np.median(values))


def live_loop(frames: int = 40) -> None:
    module = get_module("robonaut", SEED, "m1")
    module.arm.speed_factor = module.neck.speed_factor = 1e4  # type: ignore[union-attr]
    fixture = SimSphereFixture(module, SEED)
    hw = robonaut_settings(SEED, None)
    head = head_of("r1", hw)
    before = Models(hw["nominal"]["robot"], head.neck, head.T_e_r)
    truth = module.truth()
    assert truth.camera_chain is not None
    after = Models(robot_to_dict(truth.robot), robot_to_dict(truth.camera_chain), head.T_e_r)
    left = module.rig.capture().left  # the left panel's image (rendering is not the loop's)
    stages: dict[str, list[float]] = {k: [] for k in ("depth", "ball", "predictions", "draw",
                                                      "encode", "total")}
    for k in range(frames):
        fixture.operator_step(k)
        t0 = time.perf_counter()
        view = fixture.look()
        t1 = time.perf_counter()
        ball = measure_view(view, head, after)  # a solved session seeds with its models
        t2 = time.perf_counter()
        out = overlay_numbers(head, ball, view.arm_joints, view.neck_joints, before, after)
        t3 = time.perf_counter()
        px = out["_pixels"]
        grey = np.clip(255 * (2.0 - np.nan_to_num(view.depth, nan=2.0)) / 1.7, 0, 255)
        right = cv2.cvtColor(grey.astype(np.uint8), cv2.COLOR_GRAY2BGR)
        m_l = np.asarray(px["left"]["measured"] if ball.ok else [np.nan, np.nan])[None]
        m_r = np.asarray(px["right"]["measured"] if ball.ok else [np.nan, np.nan])[None]
        panels = [draw_overlay(left, m_l, np.asarray(px["left"]["before"])[None], None),
                  draw_overlay(right, m_r, None, np.asarray(px["right"]["after"])[None])]
        t4 = time.perf_counter()
        ok, _ = cv2.imencode(".jpg", np.hstack(panels), [cv2.IMWRITE_JPEG_QUALITY, 80])
        t5 = time.perf_counter()
        for key, dt in (("depth", t1 - t0), ("ball", t2 - t1), ("predictions", t3 - t2),
                        ("draw", t4 - t3), ("encode", t5 - t4), ("total", t5 - t0)):
            stages[key].append(dt)
    total = float(np.median(stages["total"]))
    print(f"1. live overlay, 640x480, {frames} frames: {1 / total:.1f} frames/s (target 10); "
          "median ms per stage: " + ", ".join(f"{k} {_median_ms(v):.1f}"
                                             for k, v in stages.items() if k != "total"))


def daily(n: int = 65) -> None:
    module = build_modules("robonaut", SEED, speed_factor=1e4)["m1"]  # the head of SEED
    fixture = SimSphereFixture(module, SEED)
    hw = robonaut_settings(SEED, None)
    head = head_of("r1", hw)
    truth = module.truth()
    assert truth.camera_chain is not None
    models = Models(robot_to_dict(truth.robot), robot_to_dict(truth.camera_chain), head.T_e_r)
    module.power_cycle()  # the day's new offsets: the models above are yesterday's
    q = fixture.configurations(n, 1)
    samples, t_ball = [], []
    for k, qq in enumerate(q):
        module.arm.move_to(qq)
        fixture.point_head()
        view = fixture.look()
        t0 = time.perf_counter()
        ball = measure_view(view, head, models)
        t_ball.append(time.perf_counter() - t0)
        if ball.ok:
            assert ball.centre_r is not None
            samples.append({"id": f"c{k:03d}", "joints": view.arm_joints.tolist(),
                            "neck": view.neck_joints.tolist(),
                            "centre_r": ball.centre_r.tolist()})
    inputs = {"robot": models.robot, "camera_chain": models.camera_chain,
              "T_e_r": head.T_e_r.tolist()}
    data = dataset_of(inputs, samples)
    t0 = time.perf_counter()
    report = train_and_hold_out(data, "offsets", train=np.arange(0, len(samples), 2))
    t_fit = time.perf_counter() - t0
    per = float(np.sum(t_ball) + t_fit) / len(samples)
    print(f"2. daily, {len(samples)} of {n} configurations logged: ball {_median_ms(t_ball):.0f} "
          f"ms per configuration, offsets fit {t_fit * 1e3:.0f} ms in all; {per:.2f} s of compute "
          f"per configuration against seed 001's {600 / 65:.1f} s (10 min for 65, with motion); "
          f"held-out RMS {report.held_out_before.fit.rms * 1e3:.1f} -> "
          f"{report.held_out_after.fit.rms * 1e3:.2f} mm")


def lab_test(scenes: int = 5) -> None:
    module = build_modules("harvester", SEED, speed_factor=1e4)["m1"]
    fixture = SimLabFixture(module, SEED)
    spec = module.spec
    rig = StereoRig(spec.rig.left, spec.rig.right, spec.rig.T_r_l)
    arm = module.arm.readings_model()
    t_loc, t_plan, n_fruit = [], [], 0
    for s in range(scenes):
        fixture.place_fruit(6, s)
        frame = module.rig.capture()
        t0 = time.perf_counter()
        found = locate_fruit(frame.left, frame.right, rig=rig, boxes=KIWIFRUIT_HSV)
        t_loc.append((time.perf_counter() - t0) / max(len(found.fruits), 1))
        for f in found.fruits:
            p_b = transform_points(spec.T_b_w, transform_points(module.rig.T_w_r(),
                                                                f.point_r[None, :]))
            t1 = time.perf_counter()
            arm.inverse_kinematics(p_b)
            t_plan.append(time.perf_counter() - t1)
            n_fruit += 1
    fixture.clear_fruit()
    print(f"3. lab test, {n_fruit} fruit in {scenes} scenes ({spec.rig.right.image_size[0]}x"
          f"{spec.rig.right.image_size[1]}): localisation {_median_ms(t_loc):.1f} ms per fruit "
          f"(seed 002: 50-56 ms), planning {_median_ms(t_plan):.2f} ms per fruit; motion is the "
          "arm's (seed 002: about 9 s to a fruit)")


if __name__ == "__main__":
    live_loop()
    daily()
    lab_test()
