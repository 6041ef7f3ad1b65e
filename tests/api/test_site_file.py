"""A site file's modules: opened through the adapters it names (here the simulator's, as a site
would name its own), with their nominal arm and T_b_w from the file; there is no automatic
fixture, so a sequence is refused with what to do instead and the marker is driven dot by
dot."""

from __future__ import annotations

import json

from fastapi.testclient import TestClient
from sqlmodel import Session

from calbench.api.app import create_app
from calbench.hardware.sim import get_module
from calbench.io.robot_format import robot_to_dict
from calbench.store import users

from .conftest import make_settings


def test_a_site_files_module_is_served_and_driven_dot_by_dot(tmp_path) -> None:
    spec = get_module("kiwifruit", 7, "m1").spec
    (tmp_path / "arm.json").write_text(json.dumps(robot_to_dict(spec.nominal)))
    rows = ", ".join(str(r) for r in spec.T_b_w_nominal.tolist())
    (tmp_path / "site.toml").write_text(f"""
[site]
name = "test bench"

[[modules]]
id = "k1"
name = "bench module"
[modules.robot]
adapter = "sim"
preset = "kiwifruit"
seed = 7
speed_factor = 200.0
[modules.camera]
adapter = "sim"
preset = "kiwifruit"
seed = 7
[modules.nominal]
robot = "arm.json"
T_b_w = [{rows}]
""")
    settings = make_settings(tmp_path / "data", sim=0).model_copy(
        update={"site_file": tmp_path / "site.toml"})
    app = create_app(settings, pages=False)
    with TestClient(app) as client:
        with Session(app.state.calbench.engine) as db:
            token, _ = users.create_token(db, role="technician", label="site")
        client.headers["Authorization"] = f"Bearer {token}"
        assert client.get("/api/v1/modules").json() == [
            {"id": "k1", "name": "bench module", "calibration_version": None}]
        sid = client.post("/api/v1/modules/k1/sessions", json={"kind": "full"}).json()["id"]
        refused = client.post(f"/api/v1/sessions/{sid}/steps/kinematic/run")
        assert refused.status_code == 409 and "no automatic fixture" in refused.json()["detail"]
        made = client.post(f"/api/v1/sessions/{sid}/steps/kinematic/dots",
                           json={"height": 0.8, "dot": 110})
        assert made.status_code == 201, made.text
        assert client.get("/api/v1/modules/k1/status").json()["harvester"] == "test bench"
