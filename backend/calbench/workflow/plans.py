"""Designed configurations for a module's arm (solve/design.py; issue 10 point 2): what
`POST /api/v1/modules/{id}/plans/kinematic` answers, the same set `calbench plan kinematic`
writes. The arm is the module's published calibration where there is one (the design is
linearised at it), else its nominal arm; the candidates are uniform within the joint limits."""

from __future__ import annotations

from typing import Any

from sqlmodel import Session

from calbench.io.configurations_format import (
    PredictedError,
    configuration_set,
    configurations_to_dict,
)
from calbench.io.robot_format import robot_from_dict
from calbench.robot.model import ArmModel
from calbench.solve.design import plan_kinematic
from calbench.store import modules as module_repo
from calbench.workflow.rig import ModuleRig


def module_arm(db: Session, rig: ModuleRig) -> tuple[ArmModel, str]:
    """The arm a plan for the module is designed at, and where it comes from ("published
    version N" or "nominal")."""
    pub = module_repo.current_publication(db, module_id=rig.module_id)
    if pub is not None and "robot" in pub.document:
        return robot_from_dict(pub.document["robot"]), f"published version {pub.version}"
    return rig.nominal_model(), "nominal"


def kinematic_plan(arm: ArmModel, n: int, *, variant: str, sigma: float, seed: int,
                   candidates: int) -> dict[str, Any]:
    """n configurations (rad) of `arm` designed for calibrating `variant` with noise sigma
    (m per axis): {"configurations": calbench/configurations@1, "n_parameters", "curve":
    [{"n", "designed_heldout_rms_m", "random_heldout_rms_m", "floor_heldout_rms_m"}]} (the
    predicted held-out RMS of designed and median random sets at n/2, n and 2n, and the floor
    no set of that size goes below)."""
    plan = plan_kinematic(arm, n, variant=variant, sigma=sigma, seed=seed,
                          n_candidates=candidates)
    d = plan.design
    configs = configuration_set(arm.name, arm.joint_names, d.joints,
                                PredictedError(d.predicted_rms, sigma, variant))
    return {"configurations": configurations_to_dict(configs),
            "n_parameters": plan.model.n_parameters,
            "curve": [{"n": p.n, "designed_heldout_rms_m": p.designed_rms,
                       "random_heldout_rms_m": p.random_rms,
                       "floor_heldout_rms_m": p.floor_rms} for p in plan.curve]}
