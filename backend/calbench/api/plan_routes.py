"""Planning what to measure: `POST /api/v1/modules/{id}/plans/kinematic`, the designed
configurations of `calbench plan kinematic` for a module's arm (workflow/plans.py)."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter
from pydantic import BaseModel, Field

from calbench.api.deps import DbDep, StateDep
from calbench.api.security import role
from calbench.workflow import plans

router = APIRouter(prefix="/api/v1", tags=["plans"])


class KinematicPlanRequest(BaseModel):
    """The command line's options of `calbench plan kinematic` (FORMATS.md)."""

    n: int = Field(..., ge=1, le=200, description="configurations to design")
    variant: Literal["full", "offsets"] = "full"
    sigma: float = Field(0.005, gt=0, le=1.0, description="measurement noise, m per axis")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the candidates")
    candidates: int = Field(1500, ge=2, le=5000, description="candidate configurations drawn")


@router.post("/modules/{module_id}/plans/kinematic", **role("technician"))
def plan_kinematic(module_id: str, body: KinematicPlanRequest, db: DbDep,
                   state: StateDep) -> dict[str, Any]:
    """N configurations within the arm's limits that minimise the predicted held-out error,
    with that prediction against N for designed and random sets; `arm` says which model the
    design is linearised at."""
    rig = state.rig(module_id)
    arm, source = plans.module_arm(db, rig)
    return {"arm": source, **plans.kinematic_plan(arm, body.n, variant=body.variant,
                                                  sigma=body.sigma, seed=body.seed,
                                                  candidates=body.candidates)}
