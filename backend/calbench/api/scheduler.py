"""The scheduler API of FORMATS.md: the modules, each one's published calibration (ETag and
304), its history, and points from the world to the base frame with inverse kinematics.

The calibration's body is the exact JSON stored at publication, served as bytes: the hot path
is the token check (cached), one indexed select and the ETag comparison."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from fastapi import APIRouter, Request, Response
from pydantic import BaseModel, Field

from calbench.api.deps import DbDep, StateDep
from calbench.api.security import role
from calbench.errors import InvalidInputError, NotFoundError
from calbench.geometry.se3 import invert
from calbench.io.robot_format import robot_from_dict
from calbench.io.schemas import schema_for
from calbench.io.uncertainty_format import arm_uncertainty_from_dict
from calbench.io.urdf import urdf_string
from calbench.solve.uncertainty import transform_points_with_std
from calbench.store import modules as module_repo

router = APIRouter(prefix="/api/v1", tags=["scheduler"])
# the one definition of the document, io's (docs/schemas/published-calibration-1.schema.json)
_CALIBRATION = {k: v for k, v in schema_for("published-calibration@1").items()
                if k not in ("$schema", "$id")}


@router.get("/modules", **role("read"))
def list_modules(db: DbDep) -> list[dict[str, Any]]:
    """The harvester's modules and the version of each one's published calibration."""
    return [{"id": m.id, "name": m.name, "calibration_version": v}
            for m, v in module_repo.list_modules_with_versions(db)]


@router.get("/modules/{module_id}/calibration", **role("read"), response_class=Response,
            responses={200: {"description": "the published calibration document",
                             "content": {"application/json": {"schema": _CALIBRATION}}},
                       304: {"description": "not modified (If-None-Match)"}})
async def calibration(module_id: str, request: Request) -> Response:
    """The module's published calibration with its version as ETag; 404 when none is."""
    got = request.app.state.calbench.publications.current(module_id)
    if got is None:
        raise NotFoundError(f"module {module_id!r} has no published calibration")
    version, body = got
    etag = f'"{version}"'
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers={"ETag": etag})
    return Response(body, media_type="application/json", headers={"ETag": etag})


@router.get("/modules/{module_id}/calibration/history", **role("read"))
def history(module_id: str, db: DbDep) -> list[dict[str, Any]]:
    """The module's published versions, newest first."""
    if module_repo.get_module(db, module_id=module_id) is None:
        raise NotFoundError(f"module {module_id!r} does not exist")
    return [dict(p.document) | {"published_by": p.published_by, "session_id": p.session_id}
            for p in module_repo.publication_history(db, module_id=module_id)]


@router.get("/modules/{module_id}/calibration/robot.urdf", **role("read"),
            response_class=Response)
def urdf(module_id: str, request: Request) -> Response:
    """The published arm as URDF, rooted at the world frame (T_w_b from the published T_b_w):
    a download for tools that read robots as URDF; 422 for an arm URDF cannot express (the
    kiwifruit arm's closed four-bar loops)."""
    got = request.app.state.calbench.publications.current(module_id)
    if got is None:
        raise NotFoundError(f"module {module_id!r} has no published calibration")
    version, body = got
    doc = json.loads(body)
    text = urdf_string(robot_from_dict(doc["robot"]), name=f"{module_id}-v{version}",
                       root="world", T_root_base=invert(np.asarray(doc["T_b_w"])))
    return Response(text, media_type="application/xml", headers={"ETag": f'"{version}"'})


class TransformRequest(BaseModel):
    points_world: list[list[float]] = Field(..., max_length=10_000)


@router.post("/modules/{module_id}/transform", **role("read"))
def transform(module_id: str, body: TransformRequest, state: StateDep) -> list[dict[str, Any]]:
    """Points in the world to the base frame with their std, joints by inverse kinematics
    and whether each is reachable within the joint limits (FORMATS.md)."""
    with state.engine.connect() as conn:
        got = module_repo.current_publication_body(conn, module_id)
    if got is None:
        raise NotFoundError(f"module {module_id!r} has no published calibration")
    doc = json.loads(got[1])
    points = np.asarray(body.points_world, dtype=np.float64)
    if points.ndim != 2 or points.shape[1:] != (3,) or not np.all(np.isfinite(points)):
        raise InvalidInputError("points_world must be a list of [x, y, z] in metres")
    arm = robot_from_dict(doc["robot"])
    cov = np.asarray(doc.get("T_b_w_cov") or np.zeros((6, 6)), dtype=np.float64)
    # the arm's term where the publication carries its parameters' covariance (a daily check's
    # keeps the full calibration's: its new offsets barely move the Jacobian)
    unc = (arm_uncertainty_from_dict(doc["arm_uncertainty"], arm)
           if doc.get("arm_uncertainty") else None)
    placed = transform_points_with_std(points, np.asarray(doc["T_b_w"]), cov, arm=unc)
    if unc is None:
        ik = arm.inverse_kinematics(placed.points_b)
        q_all, ok_all, why_all = ik.q, ik.success, ik.reasons
    else:  # transform_points_with_std ran the inverse kinematics
        assert placed.joints is not None and placed.reachable is not None
        q_all, ok_all, why_all = placed.joints, placed.reachable, placed.reasons or ()
    return [
        {"point_base": p.tolist(), "point_base_std": s.tolist(),
         "joints": q.tolist() if ok else None, "reachable": bool(ok), "reason": why or ""}
        for p, s, q, ok, why in zip(placed.points_b, placed.std_b, q_all, ok_all, why_all,
                                    strict=True)
    ]
