"""The lab test (seed 000 §6, seed 002 §3.3-3.5) through the API on a simulated kiwifruit
module after its full calibration (`demo --auto-calibrate`'s calibrate_module): single fruit
located, planned and picked, three runs; an unreachable fruit reported with the joint that
limits it and never driven to; the report's errors agree with what the calibration's own
accuracy predicts; the overview card shows the verdict.

Bound: the gripper's error is predicted as the fruit's localisation error (the published rig
and T_w_r against the truth) and the arm's own error (the kinematic fit's RMS) in quadrature,
the report's `predicted_rms_mm`; T_b_w's error is in neither, so the measured RMS must lie
within a factor 2 of it either way (0.99 on this test's seed).
"""

from __future__ import annotations

import numpy as np
import pytest

from calbench.api.autocal import calibrate_module

from .conftest import wait_job


def test_a_lab_test_before_any_published_calibration_is_refused_at_once(clients) -> None:
    # first in the file: the report fixture below calibrates m1
    tech = clients["technician"]
    assert clients["scheduler"].get("/api/v1/modules/m1/calibration").status_code == 404
    sid = tech.post("/api/v1/modules/m1/sessions", json={"kind": "labtest"}).json()["id"]
    got = tech.post(f"/api/v1/sessions/{sid}/labtest/run", json={"fruit": 2})
    assert got.status_code == 409 and "publish a full calibration" in got.json()["detail"]


@pytest.fixture(scope="module")
def report(clients) -> dict:
    tech = clients["technician"]
    calibrate_module(tech, "m1")
    created = tech.post("/api/v1/modules/m1/sessions", json={"kind": "labtest"})
    assert created.status_code == 201, created.text
    sid = created.json()["id"]
    run = tech.post(f"/api/v1/sessions/{sid}/labtest/run",
                    json={"fruit": 5, "unreachable": 1, "runs": 3})
    assert run.status_code == 202, run.text
    job = wait_job(tech, run.json()["job_id"])
    assert job["state"] == "done", job
    step = tech.get(f"/api/v1/sessions/{sid}/steps/pick").json()
    driven = next(c for c in step["captures"] if c["meta"]["driven"])
    entered = tech.put(f"/api/v1/sessions/{sid}/steps/pick/measurements",  # a technician's ruler
                       json=[{"key": f"c{driven['seq']:03d}", "dx": 0.003, "dy": -0.004}])
    assert entered.status_code == 200, entered.text
    assert tech.post(f"/api/v1/sessions/{sid}/steps/pick/solve").status_code == 202
    solve = tech.post(f"/api/v1/sessions/{sid}/steps/report/solve")
    assert solve.status_code == 202, solve.text
    assert wait_job(tech, solve.json()["job_id"])["state"] == "done"
    step = tech.get(f"/api/v1/sessions/{sid}/steps/pick").json()
    return {"sid": sid, "doc": tech.get(f"/api/v1/sessions/{sid}/steps/report").json()["result"],
            "attempts": step["captures"]}


def test_every_reachable_fruit_is_picked_within_the_threshold(report) -> None:
    doc = report["doc"]
    assert doc["runs"] == 3 and doc["located"] == 18 and doc["driven"] == 15
    assert doc["success_rate"] == pytest.approx(15 / 18)
    assert doc["passed"] is True
    assert len(doc["per_fruit"]) == 5 and all(f["n"] == 3 for f in doc["per_fruit"])
    assert doc["repeatability"]["fruit"] == 5
    assert doc["repeatability"]["max_mm"] < doc["errors_mm"]["max"]
    times = doc["time_per_fruit_s"]
    assert times["localise"] > 0 and times["plan"] > 0 and times["motion"] > 0


def test_the_errors_agree_with_the_calibrations_accuracy(report) -> None:
    doc = report["doc"]
    ratio = doc["errors_mm"]["rms"] / doc["predicted_rms_mm"]
    assert 0.5 < ratio < 2, (doc["errors_mm"], doc["predicted_rms_mm"])
    assert doc["errors_mm"]["max"] < doc["threshold_mm"]


def test_an_unreachable_fruit_is_reported_with_its_joint_and_never_driven_to(report) -> None:
    unreachable = report["doc"]["unreachable"]
    assert len(unreachable) == 3  # the same fruit in each run
    assert len({u["fruit"] for u in unreachable}) == 1
    for u in unreachable:
        assert "theta" in u["reason"] and "would need" in u["reason"], u
    never = [c for c in report["attempts"] if not c["meta"]["reachable"]]
    assert never and all(c["joints"] is None and not c["meta"]["driven"] for c in never)
    reached = np.array([c["meta"]["reached_w"] for c in report["attempts"]
                        if c["meta"]["driven"]])
    target = np.asarray(never[0]["meta"]["true_w"])
    assert np.min(np.linalg.norm(reached - target, axis=1)) > 0.05


def test_the_overview_shows_the_lab_test(clients, report) -> None:
    status = clients["viewer"].get("/api/v1/modules/m1/status").json()
    assert status["lab_test"]["session_id"] == report["sid"]
    assert status["lab_test"]["passed"] is True


def test_a_technicians_measured_offset_goes_with_its_attempt(report) -> None:
    measured = [a for a in report["doc"]["per_attempt"] if a["measured_mm"] is not None]
    assert len(measured) == 1
    assert measured[0]["measured_mm"] == pytest.approx(5.0)  # hypot(3, 4) mm
    assert measured[0]["error_mm"] != pytest.approx(5.0)  # the simulator's truth stays

