"""The lab test of a calibrated module (seed 000 §6, seed 002 §3.3-3.5): running it and its
report.

A run captures one stereo frame of the fruit before the module, finds the fruit by their
colour blobs and triangulates them with the published rig (vision/locate/fruit.py), takes each
centre to the base frame with the published T_w_r and T_b_w, and plans the arm's joints with
the published arm's inverse kinematics within the joint limits. A fruit with no solution is
recorded unreachable with the reason (the joint and its limit, or the reach) and is never
driven to; the others are driven to in turn, and the gripper's error is recorded against the
fruit's true centre (the FruitFixture's truth: the simulator's; a real module's technician
measures it). Every attempt is a capture of the "pick" step (joints = the planned joints, None
when not driven; meta below), so a repeated run adds attempts and the report sees them all.
Times per fruit: localisation (the frame's blob finding and triangulation shared among the
fruit it found), planning (the inverse kinematics), motion (the move, at the simulator's time
compression on the simulator).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from sqlmodel import Session

from calbench.errors import ConflictError, DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import transform_points
from calbench.hardware.protocols import FruitFixture
from calbench.io.robot_format import robot_from_dict
from calbench.io.stereo_format import stereo_from_dict
from calbench.solve.repeatability import repeatability
from calbench.store import modules as module_repo
from calbench.store import sessions as session_repo
from calbench.vision.detect.blobs import HSVBox
from calbench.vision.locate import locate_fruit
from calbench.workflow import sessions
from calbench.workflow.capture import dot_key
from calbench.workflow.labtest import PICK, REPORT
from calbench.workflow.rig import ModuleRig
from calbench.workflow.solvers import Context

KIWIFRUIT_HSV: tuple[HSVBox, ...] = (((5, 90, 40), (25, 255, 200)),)
"""Kiwifruit's brown skin (OpenCV hue 10-20, saturated, not bright) against the green canopy
(hue near 60) and the pale sky through its gaps."""

THRESHOLD_M = 0.01
"""A module fails its lab test when a reached fruit's error exceeds this (m), unless the site
sets `labtest.threshold_m` in the module's hardware settings: the kiwifruit gripper's fingers
close around a fruit about 65 mm wide from 10 mm off its centre (seed 000 §6 counts picked,
dropped and unpicked fruit)."""


def published_calibration(db: Session, module_id: str) -> dict[str, Any]:
    """The module's current calibration document with its version; ConflictError when it has
    none with a rig and an arm."""
    pub = module_repo.current_publication(db, module_id=module_id)
    if pub is None or not {"stereo", "T_w_r", "robot", "T_b_w"} <= set(pub.document):
        raise ConflictError(
            f"module {module_id} has no published calibration with a rig and an arm: run and "
            "publish a full calibration before its lab test")
    return dict(pub.document) | {"version": pub.version}


def fruit_fixture(rig: ModuleRig) -> FruitFixture:
    fixture = rig.fixture
    if not isinstance(fixture, FruitFixture):
        raise ConflictError(
            f"module {rig.module_id} has no fruit fixture in this server: on real hardware "
            "hang the fruit, capture, and enter the gripper's errors you measure")
    return fixture


def run_labtest(db: Session, rig: ModuleRig, session_id: int, *, fruit: int, unreachable: int,
                runs: int, progress) -> int:
    """Place the fruit, then `runs` runs of locate, plan and drive (module docstring); the
    attempts recorded. Each attempt is committed as it is made."""
    cal, _, _ = sessions.require_open(db, session_id, PICK)
    doc = published_calibration(db, cal.module_id)
    fixture = fruit_fixture(rig)
    stereo = stereo_from_dict(doc["stereo"])
    T_w_r, T_b_w = np.asarray(doc["T_w_r"], np.float64), np.asarray(doc["T_b_w"], np.float64)
    model = robot_from_dict(doc["robot"])
    made = 0
    with rig.lock:
        fixture.place_fruit(fruit, session_id, unreachable=unreachable)
        try:
            for run in range(runs):
                progress(run / runs, f"run {run + 1} of {runs}: locating the fruit")
                frame = rig.camera.capture()  # the frame's exposure is not localisation
                t0 = time.perf_counter()
                found = locate_fruit(frame.left, frame.right, rig=stereo, boxes=KIWIFRUIT_HSV)
                t_loc = (time.perf_counter() - t0) / max(len(found.fruits), 1)
                order = sorted(range(len(found.fruits)),
                               key=lambda k: float(found.fruits[k].point_r[0]))
                for k in order:
                    f = found.fruits[k]
                    _attempt(db, rig, fixture, model, session_id, run, k,
                             transform_points(T_w_r, f.point_r[None, :])[0],
                             None if f.std is None else T_w_r[:3, :3] @ f.std, T_b_w, t_loc,
                             int(doc["version"]))
                    made += 1
                rig.robot.home()
        finally:
            fixture.clear_fruit()
    sessions.mark_capturing(db, session_id, PICK)
    return made


def _attempt(db: Session, rig: ModuleRig, fixture: FruitFixture, model, session_id: int,
             run: int, k: int, p_w, std_w, T_b_w, t_loc: float, version: int) -> None:
    """Plan and, when reachable, drive to one located fruit; store the attempt."""
    t1 = time.perf_counter()
    p_b = transform_points(T_b_w, p_w[None, :])[0]
    ik = model.inverse_kinematics(p_b[None, :])
    t_plan = time.perf_counter() - t1
    meta: dict[str, Any] = {
        "run": run, "blob": k, "located_w": p_w.tolist(), "target_b": p_b.tolist(),
        "std_w": None if std_w is None else np.abs(std_w).tolist(), "calibration": version,
        "reachable": bool(ik.success[0]), "reason": ik.reasons[0], "t_localise_s": t_loc,
        "t_plan_s": t_plan, "t_motion_s": 0.0, "driven": False}
    truth = fixture.fruit_truth()
    if truth is not None:
        i = int(np.argmin(np.linalg.norm(truth - p_w, axis=1)))
        meta.update({"fruit": i, "true_w": truth[i].tolist(),
                     "located_error_m": float(np.linalg.norm(truth[i] - p_w))})
    q = None
    if ik.success[0]:
        q = ik.q[0]
        t2 = time.perf_counter()
        rig.move_to(q)
        meta["t_motion_s"] = time.perf_counter() - t2
        meta["driven"] = True
        reached = fixture.gripper_truth()
        if reached is not None and truth is not None:
            meta["reached_w"] = reached.tolist()
            meta["error_m"] = float(np.linalg.norm(reached - truth[meta["fruit"]]))
    session_repo.add_capture(db, session_id=session_id, step_name=PICK,
                             joints=None if q is None else q.tolist(), meta=meta)


def solver_inputs(db: Session, session_id: int, name: str,
                  hardware: Mapping[str, Any]) -> dict[str, Any]:
    """The pick step's check ({} once there are attempts) or the report's inputs: the kept
    attempts, the site's threshold and the published calibration's own accuracy (its
    kinematic fit RMS `noise_m`). The gripper's offset from its fruit that a technician
    measured and entered (the step's readings, keyed by the attempt's `c001`..., dx and dy m
    across the fruit) goes with its attempt as "measured_m"; where the attempt has no truth
    (real hardware) it is the attempt's error."""
    cal, _, _ = sessions.get_step(db, session_id, name)
    readings = {m.key: float(np.hypot(m.dx, m.dy)) for m in session_repo.list_measurements(
        db, session_id=session_id, step_name=PICK)}
    attempts = []
    for c in session_repo.list_captures(db, session_id=session_id, step_name=PICK,
                                        include_dropped=False):
        a = dict(c.meta, seq=c.seq, measured_m=readings.get(dot_key(c.seq)))
        if a.get("error_m") is None and a["measured_m"] is not None and a["driven"]:
            a["error_m"] = a["measured_m"]
        attempts.append(a)
    if not attempts:
        raise InvalidInputError("the lab test has no attempts yet: run it first")
    if name == PICK:
        return {}
    doc = published_calibration(db, cal.module_id)
    threshold = float(hardware.get("labtest", {}).get("threshold_m", THRESHOLD_M))
    return {"attempts": attempts, "threshold_m": threshold,
            "noise_m": float(doc.get("noise_m") or 0.0), "calibration": doc["version"]}


def solve_labtest(inputs: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """The lab test's report, as seed 002 gives it: success rate (reached within the
    threshold over the fruit located), the error per attempt and per fruit, repeatability
    over the runs (solve/repeatability.py on the reached positions of the fruit reached in
    every run), the time per fruit split into localisation, planning and motion, the
    unreachable fruit with their reasons, the error the calibration predicts (the fruit's
    localisation error against the truth and the arm's kinematic noise, in quadrature; the
    triangulation's own std, 0.5 px of centre noise, beside it), and pass or fail."""
    ctx.progress(0.2, "summarising the attempts")
    attempts = list(inputs["attempts"])
    threshold = float(inputs["threshold_m"])
    driven = [a for a in attempts if a["driven"]]
    measured = [a for a in driven if a.get("error_m") is not None]
    if not measured:
        raise DegenerateDataError("no attempt has a measured error: enter the gripper's errors")
    errors = np.array([a["error_m"] for a in measured])
    picked = int(np.sum(errors <= threshold))
    per_fruit: dict[int, list[float]] = {}
    for a in measured:
        per_fruit.setdefault(int(a["fruit"]), []).append(float(a["error_m"]))
    # the gripper's error should be the fruit's localisation error (the rig, T_w_r) and the
    # arm's own error (the kinematic fit's RMS, T_b_w) in quadrature
    located = [a["located_error_m"] ** 2 for a in measured if a.get("located_error_m")]
    predicted = float(np.sqrt(inputs["noise_m"] ** 2 + (np.mean(located) if located else 0.0)))
    loc_std = [float(np.sqrt(np.sum(np.square(a["std_w"])))) for a in measured if a.get("std_w")]
    runs = sorted({int(a["run"]) for a in attempts})
    report: dict[str, Any] = {
        "runs": len(runs), "located": len(attempts), "driven": len(driven),
        "picked": picked, "success_rate": picked / len(attempts),
        "errors_mm": {"mean": float(1e3 * errors.mean()), "max": float(1e3 * errors.max()),
                      "rms": float(1e3 * np.sqrt(np.mean(errors**2)))},
        "per_attempt": [{"seq": a["seq"], "run": a["run"], "fruit": a.get("fruit"),
                         "error_mm": None if a.get("error_m") is None else 1e3 * a["error_m"],
                         "measured_mm": None if a.get("measured_m") is None
                         else 1e3 * a["measured_m"],
                         "located_error_mm": None if a.get("located_error_m") is None
                         else 1e3 * a["located_error_m"],
                         "true_w": a.get("true_w"), "reachable": a["reachable"],
                         "reason": a["reason"]} for a in attempts],
        "per_fruit": [{"fruit": i, "mean_error_mm": 1e3 * float(np.mean(v)), "n": len(v)}
                      for i, v in sorted(per_fruit.items())],
        "unreachable": [{"seq": a["seq"], "run": a["run"], "fruit": a.get("fruit"),
                         "located_w": a["located_w"], "reason": a["reason"]}
                        for a in attempts if not a["reachable"]],
        "time_per_fruit_s": {k: float(np.mean([a[f"t_{k}_s"] for a in driven] or [0.0]))
                             for k in ("localise", "plan", "motion")},
        "predicted_rms_mm": 1e3 * predicted, "threshold_mm": 1e3 * threshold,
        "located_rms_mm": 1e3 * float(np.sqrt(np.mean(located))) if located else None,
        "triangulation_std_mm": 1e3 * float(np.mean(loc_std)) if loc_std else None,
        "arm_noise_mm": 1e3 * float(inputs["noise_m"]),
        "calibration": inputs.get("calibration"),
    }
    report["repeatability"] = _repeatability(measured, runs)
    report["passed"] = bool(errors.max() <= threshold and picked == len(driven))
    return report


def _repeatability(measured: list[Mapping[str, Any]], runs: list[int]) -> dict[str, Any] | None:
    """Seed 002 §3.4 on the reached positions (K runs, N fruit reached in every run)."""
    if len(runs) < 2:
        return None
    by = {(int(a["run"]), int(a["fruit"])): a["reached_w"] for a in measured}
    fruit = sorted({f for _, f in by if all((r, f) in by for r in runs)})
    if not fruit:
        return None
    rep = repeatability(np.array([[by[(r, f)] for f in fruit] for r in runs]))
    return {"fruit": len(fruit), "stability_percent": rep.stability_percent,
            "mean_mm": rep.mean_mm, "max_mm": rep.max_mm, "iso9283_mm": rep.iso9283_mm}


def latest_verdict(db: Session, module_id: str) -> dict[str, Any] | None:
    """The newest solved lab test of the module: session, passed, success rate, errors; None
    when it has none (the overview card shows it)."""
    for cal in session_repo.list_sessions(db, module_id=module_id):
        if cal.kind != "labtest" or cal.id is None:
            continue
        doc = sessions.step_results(db, cal.id).get(REPORT)
        if doc is not None:
            return {"session_id": cal.id, "passed": doc["passed"],
                    "success_rate": doc["success_rate"], "errors_mm": doc["errors_mm"],
                    "threshold_mm": doc["threshold_mm"], "calibration": doc["calibration"],
                    "unreachable": len(doc["unreachable"])}
    return None


LABTEST_SOLVERS = {"labtest": solve_labtest}
