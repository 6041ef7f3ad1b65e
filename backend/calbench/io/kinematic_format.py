"""calbench/kinematic-dataset@1 and kinematic-result@1 (docs/formats.md) <-> dataclasses.

Readers refuse an unknown format or version, NaN or missing numbers and wrong joint counts
with an InvalidInputError naming the sample id; unknown extra keys are ignored. What is
physically implausible is refused too, in one pass in the order of the keys (io/checks.py): a
joint reading outside the robot's limits (or beyond three turns for a joint without limits), a
point beyond 100 m, a T_measurement_base that is not rigid, a weight that is not positive, a
sample id seen before. The result
document carries, beyond FORMATS.md's keys, "solve_seconds", "method", "loss", "camera_chain"
(closed loop), "down_weighted" and "samples" (id, residual xyz in m, error in m).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from calbench.errors import InvalidInputError
from calbench.io._document import check_format, read_document, write_document
from calbench.io.checks import (
    check_finite,
    check_joints,
    check_new_id,
    check_point,
    check_positive,
    check_rigid,
)
from calbench.io.robot_format import robot_from_dict, robot_to_dict
from calbench.solve.kinematic import (
    Evaluation,
    FitSummary,
    KinematicDataset,
    KinematicResult,
    ParameterEstimate,
)

R = TypeVar("R")
DATASET_FORMAT = "calbench/kinematic-dataset@1"
RESULT_FORMAT = "calbench/kinematic-result@1"
VARIANTS = ("full", "offsets")


def _numbers(value: Any, n: int, what: str, sample: str) -> list[float]:
    """A list of n finite numbers, or InvalidInputError naming the sample."""
    if not isinstance(value, list | tuple) or len(value) != n:
        got = len(value) if isinstance(value, list | tuple) else type(value).__name__
        raise InvalidInputError(f"sample {sample!r}: {what} must have {n} values, got {got}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InvalidInputError(
                f"sample {sample!r}: {what} contains {v!r}, not a finite number"
            )
        out.append(float(v))
    return out


def _in_sample(sid: str, check: Callable[..., R], *args: Any) -> R:
    """check(*args), its InvalidInputError ending with the sample's id (the path in the
    message names the sample's index)."""
    try:
        return check(*args)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{exc} (sample {sid!r})") from exc


def dataset_from_dict(d: Any, source: str = "kinematic dataset") -> KinematicDataset:
    """Read a calbench/kinematic-dataset@1 document (a dict parsed from JSON); one pass of
    checks in the order of the keys (module docstring), the first failure reported."""
    check_format(d, DATASET_FORMAT, "kinematic dataset", source)
    if "robot" not in d or "samples" not in d:
        raise InvalidInputError(f"{source}: needs 'robot' and 'samples'")
    robot = robot_from_dict(d["robot"])
    T = d.get("T_measurement_base")
    T_m_b = np.eye(4) if T is None else check_rigid(T, "T_measurement_base")
    chain = robot_from_dict(d["camera_chain"]) if d.get("camera_chain") is not None else None
    samples = d["samples"]
    if not isinstance(samples, list) or not samples:
        raise InvalidInputError(f"{source}: 'samples' must be a non-empty list")
    n_joints = len(robot.joint_names)
    ids: list[str] = []
    seen: set[str] = set()
    joints, points, weights, camera_joints = [], [], [], []
    for k, s in enumerate(samples):
        sid = str(s.get("id", f"#{k}")) if isinstance(s, Mapping) else f"#{k}"
        if not isinstance(s, Mapping):
            raise InvalidInputError(f"sample {sid!r}: expected an object")
        if sid in seen:
            raise InvalidInputError(
                f"{source}: samples[{k}]: sample id {sid!r} appears more than once")
        seen.add(sid)
        ids.append(sid)
        q = _numbers(s.get("joints"), n_joints, "joints", sid)
        joints.append(_in_sample(sid, check_joints, q, f"samples[{k}].joints", robot.lower,
                                 robot.upper))
        p = _numbers(s.get("point"), 3, "point", sid)
        points.append(_in_sample(sid, check_point, p, f"samples[{k}].point"))
        weight = _numbers([s.get("weight", 1.0)], 1, "weight", sid)[0]
        if weight <= 0:
            raise InvalidInputError(f"sample {sid!r}: weight must be positive, got {weight}")
        weights.append(weight)
        if chain is None and "camera_joints" in s:
            raise InvalidInputError(
                f"sample {sid!r} has 'camera_joints' but the dataset has no 'camera_chain' "
                "(the robot@1 model of the camera's own chain)"
            )
        if chain is not None:
            cq = _numbers(s.get("camera_joints"), len(chain.joint_names), "camera_joints", sid)
            camera_joints.append(_in_sample(sid, check_joints, cq, f"samples[{k}].camera_joints",
                                            chain.lower, chain.upper))
    return KinematicDataset(
        robot=robot,
        joints=np.array(joints),
        points=np.array(points),
        T_m_b=T_m_b,
        weights=np.array(weights),
        ids=tuple(ids),
        camera_chain=chain,
        camera_joints=np.array(camera_joints) if chain is not None else None,
        measurement_frame=str(d.get("measurement_frame", "camera")),
    )


def dataset_to_dict(dataset: KinematicDataset) -> dict[str, Any]:
    """Write a data set as a calbench/kinematic-dataset@1 document."""
    samples = []
    for k, sid in enumerate(dataset.ids):
        s: dict[str, Any] = {"id": sid, "joints": dataset.joints[k].tolist(),
                             "point": dataset.points[k].tolist()}
        if dataset.weights[k] != 1.0:
            s["weight"] = float(dataset.weights[k])
        if dataset.camera_joints is not None:
            s["camera_joints"] = dataset.camera_joints[k].tolist()
        samples.append(s)
    out: dict[str, Any] = {
        "format": DATASET_FORMAT,
        "robot": robot_to_dict(dataset.robot),
        "measurement_frame": dataset.measurement_frame,
        "T_measurement_base": dataset.T_m_b.tolist(),
    }
    if dataset.camera_chain is not None:
        out["camera_chain"] = robot_to_dict(dataset.camera_chain)
    out["samples"] = samples
    return out


def result_to_dict(result: KinematicResult) -> dict[str, Any]:
    """Write a calibration result as a calbench/kinematic-result@1 document."""
    ev = result.evaluation
    out: dict[str, Any] = {
        "format": RESULT_FORMAT,
        "variant": result.variant,
        "robot": robot_to_dict(result.robot),
        "T_measurement_base": result.T_m_b.tolist(),
        "fit": {"rms": result.fit.rms, "mean": result.fit.mean, "max": result.fit.max,
                "n": result.fit.n},
        "parameters": [{"name": p.name, "nominal": p.nominal, "estimate": p.estimate,
                        "std": p.std} for p in result.parameters],
        "unidentifiable": list(result.unidentifiable),
        "solve_seconds": result.solve_seconds,
        "method": result.method,
        "loss": result.loss,
        "down_weighted": list(result.down_weighted),
    }
    if result.camera_chain is not None:
        out["camera_chain"] = robot_to_dict(result.camera_chain)
    out["samples"] = [{"id": sid, "residual": ev.residuals[k].tolist(),
                       "error": float(ev.errors[k])} for k, sid in enumerate(ev.ids)]
    return out


def _result_samples(samples: Any) -> Evaluation:
    """The per-sample residuals of a result: unique ids, finite residuals, errors >= 0 (the
    fit is filled in by the caller)."""
    if not isinstance(samples, list):
        raise InvalidInputError("'samples' must be a list")
    ids: list[str] = []
    seen: set[str] = set()
    residuals, errors = [], []
    for k, s in enumerate(samples):
        where = f"samples[{k}]"
        if not isinstance(s, Mapping) or not {"id", "residual", "error"} <= s.keys():
            raise InvalidInputError(f"{where} must be an object with 'id', 'residual', 'error'")
        check_new_id(seen, str(s["id"]), where)
        ids.append(str(s["id"]))
        residuals.append(check_point(s["residual"], f"{where}.residual"))
        errors.append(check_positive(s["error"], f"{where}.error", "m", zero=True))
    empty = FitSummary(0.0, 0.0, 0.0, 0)
    return Evaluation(tuple(ids), np.array(residuals, dtype=np.float64).reshape(-1, 3),
                      np.array(errors, dtype=np.float64), empty)


def _fit(fit: Any) -> FitSummary:
    if not isinstance(fit, Mapping):
        raise InvalidInputError("'fit' must be an object with 'rms', 'mean', 'max' and 'n'")
    rms, mean, top = (check_positive(fit.get(k), f"fit.{k}", "m", zero=True)
                      for k in ("rms", "mean", "max"))
    n = fit.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise InvalidInputError(f"fit.n must be a count of samples, got {n!r}")
    return FitSummary(rms, mean, top, n)


def _parameters(parameters: Any) -> tuple[ParameterEstimate, ...]:
    if not isinstance(parameters, list):
        raise InvalidInputError("'parameters' must be a list")
    out = []
    for k, p in enumerate(parameters):
        where = f"parameters[{k}]"
        if not isinstance(p, Mapping) or not isinstance(p.get("name"), str):
            raise InvalidInputError(f"{where} must be an object with a string 'name'")
        out.append(ParameterEstimate(
            p["name"], check_finite(p.get("nominal"), f"{where}.nominal"),
            check_finite(p.get("estimate"), f"{where}.estimate"),
            check_positive(p.get("std"), f"{where}.std", zero=True)))
    return tuple(out)


def _names(value: Any, key: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise InvalidInputError(f"{key!r} must be a list of names")
    return tuple(value)


def result_from_dict(d: Any, source: str = "kinematic result") -> KinematicResult:
    """Read a calbench/kinematic-result@1 document; one pass of checks in the order of the
    keys (the robot, a rigid T_measurement_base, non-negative fit statistics, finite
    parameters, unique sample ids), the first failure reported."""
    check_format(d, RESULT_FORMAT, "kinematic result", source)
    missing = [k for k in ("variant", "robot", "T_measurement_base", "fit") if k not in d]
    if missing:
        raise InvalidInputError(f"{source}: the result has no {', '.join(map(repr, missing))}")
    if d["variant"] not in VARIANTS:
        raise InvalidInputError(
            f"{source}: unknown variant {d['variant']!r} (known: {', '.join(VARIANTS)})"
        )
    robot = robot_from_dict(d["robot"])
    T = check_rigid(d["T_measurement_base"], "T_measurement_base")
    fit = _fit(d["fit"])
    parameters = _parameters(d.get("parameters", []))
    unidentifiable = _names(d.get("unidentifiable", []), "unidentifiable")
    solve_seconds = check_positive(d.get("solve_seconds", 0.0), "solve_seconds", "s", zero=True)
    method, loss = d.get("method", "lm"), d.get("loss", "linear")
    if not isinstance(method, str) or not isinstance(loss, str):
        raise InvalidInputError("'method' and 'loss' must be names")
    down_weighted = _names(d.get("down_weighted", []), "down_weighted")
    chain = robot_from_dict(d["camera_chain"]) if d.get("camera_chain") else None
    ev = _result_samples(d.get("samples", []))
    return KinematicResult(
        variant=str(d["variant"]),
        robot=robot,
        T_m_b=T,
        fit=fit,
        parameters=parameters,
        unidentifiable=unidentifiable,
        solve_seconds=solve_seconds,
        evaluation=Evaluation(ev.ids, ev.residuals, ev.errors, fit),
        camera_chain=chain,
        down_weighted=down_weighted,
        method=method,
        loss=loss,
    )


def read_kinematic_dataset(path: str | Path) -> KinematicDataset:
    """Read a calbench/kinematic-dataset@1 JSON file; errors name the file and the sample."""
    return read_document(
        path, "kinematic dataset", lambda doc: dataset_from_dict(doc, str(path))
    )


def read_kinematic_result(path: str | Path) -> KinematicResult:
    """Read a calbench/kinematic-result@1 JSON file; errors name the file."""
    return read_document(path, "kinematic result", lambda doc: result_from_dict(doc, str(path)))


def write_json(path: str | Path, document: Mapping[str, Any]) -> None:
    """Write a document as indented JSON (SI units, matrices as lists of rows), atomically:
    a failure leaves an existing file at `path` untouched (`_document.write_document`)."""
    write_document(path, document, indent=1)
