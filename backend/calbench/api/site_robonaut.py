"""A simulated Robonaut-like module for the hand-eye sessions (seed 001): `CALBENCH_SIM_ROBONAUT`
(`Settings.sim_robonaut`) opens module `r1` beside the `--sim N` harvester modules, from the
simulator's `robonaut` preset (a 7-DOF arm with the sphere fixture in its hand, a 2-DOF neck
carrying the stereo head), with `SimSphereFixture` as its head and operator.

Its stored hardware settings carry what a site knows of such a module before a hand-eye
calibration: the nominal arm (seed 001 Table 1) with T_b_w = I (the world is the chest, the
arm's root), and the head ("head"): the nominal neck, T_e_r and the stereo rig. The rig and
T_e_r come from the head's own calibration, which comes before a hand-eye one (an intrinsics
and stereo calibration of the head, and the maker's camera mount); the simulator hands over
its truth for them, so the hand-eye session is judged on the arm and the neck alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlmodel import Session

from calbench.api.site import SIM_SPEED
from calbench.hardware.registry import open_adapter
from calbench.hardware.sim import get_module
from calbench.hardware.sim.sphere_rig import SimSphereFixture
from calbench.io.robot_format import robot_to_dict
from calbench.io.stereo_format import stereo_to_dict
from calbench.store import modules as module_repo
from calbench.vision.stereo import StereoRig
from calbench.workflow.rig import ModuleRig, rig_from_settings

MODULE_ID = "r1"
PRESET = "robonaut"


def robonaut_settings(seed: int, camera_scale: float | None) -> dict[str, Any]:
    """The stored hardware settings of the simulated Robonaut module (module docstring)."""
    module = get_module(PRESET, seed, "m1", camera_scale=camera_scale)
    spec = module.spec
    assert spec.neck is not None, "the robonaut preset has a neck"
    adapter: dict[str, Any] = {"adapter": "sim", "preset": PRESET, "seed": seed, "module": "m1",
                               "speed_factor": SIM_SPEED}
    if camera_scale is not None:
        adapter["camera_scale"] = camera_scale
    rig = spec.rig
    return {
        "robot": adapter, "camera": {k: v for k, v in adapter.items() if k != "speed_factor"},
        "nominal": {"robot": robot_to_dict(spec.nominal), "T_b_w": np.eye(4).tolist()},
        "head": {"neck": robot_to_dict(spec.neck.nominal), "T_e_r": spec.neck.T_e_r.tolist(),
                 "stereo": stereo_to_dict(StereoRig(rig.left, rig.right, rig.T_r_l)),
                 "radius": spec.sphere_radius},
    }


def open_robonaut_module(db: Session, seed: int,
                         camera_scale: float | None = None) -> dict[str, ModuleRig]:
    """Store and open the simulated Robonaut module r1; {"r1": its rig}."""
    settings = robonaut_settings(seed, camera_scale)
    module_repo.upsert_module(db, module_id=MODULE_ID, name="robonaut (simulated)",
                              harvester="simulated robonaut", position=10, hardware=settings,
                              board={})  # no board: its sessions use the sphere
    robot = open_adapter("sim", "robot", settings["robot"])
    camera = open_adapter("sim", "camera", settings["camera"])
    fixture = SimSphereFixture(get_module(PRESET, seed, "m1", camera_scale=camera_scale), seed)
    return {MODULE_ID: rig_from_settings(MODULE_ID, settings, robot, camera,
                                         fixture)}  # type: ignore[arg-type]
