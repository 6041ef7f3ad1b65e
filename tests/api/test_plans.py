"""`POST /api/v1/modules/{id}/plans/kinematic`: the designed configurations of `calbench plan
kinematic` for a module's arm, through the API, and its refusals."""

from __future__ import annotations

import numpy as np

from calbench.io.configurations_format import configurations_from_dict
from calbench.solve.design import design_model, heldout_rms, uniform_configurations


def test_a_plan_is_within_the_limits_and_predicts_below_random_sets(clients) -> None:
    got = clients["technician"].post("/api/v1/modules/m1/plans/kinematic",
                                     json={"n": 10, "sigma": 0.001, "seed": 3})
    assert got.status_code == 200, got.text
    body = got.json()
    assert body["arm"] == "nominal"
    configs = configurations_from_dict(body["configurations"])
    rig = clients.app.state.calbench.rigs["m1"]
    assert configs.joints.shape == (10, len(rig.robot.joint_names))
    assert np.all(configs.joints >= rig.robot.lower) and np.all(configs.joints <= rig.robot.upper)
    assert configs.predicted is not None and configs.predicted.sigma == 0.001
    curve = {p["n"]: p for p in body["curve"]}
    assert set(curve) == {5, 10, 20}
    assert all(p["floor_heldout_rms_m"] <= p["designed_heldout_rms_m"] < p["random_heldout_rms_m"]
               for p in curve.values())
    assert curve[10]["designed_heldout_rms_m"] == configs.predicted.heldout_rms
    # judged on other candidates than the plan's own: still below random sets of its size
    arm = rig.nominal_model()
    q = np.vstack([configs.joints, uniform_configurations(arm, 800, np.random.default_rng(9))])
    model = design_model(arm, q)
    rng = np.random.default_rng(1)
    random = np.median([heldout_rms(model, 10 + rng.choice(800, 10, replace=False), 0.001)
                        for _ in range(30)])
    assert heldout_rms(model, np.arange(10), 0.001) < 0.8 * random


def test_a_plan_that_cannot_be_made_is_refused_with_the_reason(clients) -> None:
    tech = clients["technician"]
    url = "/api/v1/modules/m1/plans/kinematic"
    too_few = tech.post(url, json={"n": 3})
    assert too_few.status_code == 422 and "ask for at least" in too_few.json()["detail"]
    small = tech.post(url, json={"n": 10, "candidates": 15})
    assert small.status_code == 422 and "at least 2 n = 20" in small.json()["detail"]
    assert tech.post(url, json={"n": 10, "variant": "dh"}).status_code == 422
    assert tech.post(url, json={"n": 10, "sigma": -1}).status_code == 422
    missing = tech.post("/api/v1/modules/nowhere/plans/kinematic", json={"n": 10})
    assert missing.status_code == 404 and "nowhere" in missing.json()["detail"]
    assert clients["viewer"].post(url, json={"n": 10}).status_code == 403
