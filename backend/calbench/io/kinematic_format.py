"""calbench/kinematic-dataset@1 and kinematic-result@1 (docs/formats.md) <-> dataclasses.

Readers refuse an unknown format or version, NaN or missing numbers and wrong joint counts
with an InvalidInputError naming the sample id; unknown extra keys are ignored. The result
document carries, beyond FORMATS.md's keys, "solve_seconds", "method", "loss", "camera_chain"
(closed loop), "down_weighted" and "samples" (id, residual xyz in m, error in m).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from calbench.errors import InvalidInputError
from calbench.io._document import check_format, read_document, write_document
from calbench.io.robot_format import robot_from_dict, robot_to_dict
from calbench.solve.kinematic import (
    Evaluation,
    FitSummary,
    KinematicDataset,
    KinematicResult,
    ParameterEstimate,
)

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


def _matrix(value: Any, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be a 4x4 matrix (list of rows)") from exc
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{what} must be a 4x4 matrix of finite numbers")
    return arr


def dataset_from_dict(d: Any, source: str = "kinematic dataset") -> KinematicDataset:
    """Read a calbench/kinematic-dataset@1 document (a dict parsed from JSON)."""
    check_format(d, DATASET_FORMAT, "kinematic dataset", source)
    if "robot" not in d or "samples" not in d:
        raise InvalidInputError(f"{source}: needs 'robot' and 'samples'")
    robot = robot_from_dict(d["robot"])
    chain = robot_from_dict(d["camera_chain"]) if d.get("camera_chain") is not None else None
    samples = d["samples"]
    if not isinstance(samples, list) or not samples:
        raise InvalidInputError(f"{source}: 'samples' must be a non-empty list")
    n_joints = len(robot.joint_names)
    ids, joints, points, weights, camera_joints = [], [], [], [], []
    for k, s in enumerate(samples):
        sid = str(s.get("id", f"#{k}")) if isinstance(s, Mapping) else f"#{k}"
        if not isinstance(s, Mapping):
            raise InvalidInputError(f"sample {sid!r}: expected an object")
        ids.append(sid)
        joints.append(_numbers(s.get("joints"), n_joints, "joints", sid))
        points.append(_numbers(s.get("point"), 3, "point", sid))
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
            camera_joints.append(_numbers(s.get("camera_joints"), len(chain.joint_names),
                                          "camera_joints", sid))
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise InvalidInputError(f"{source}: sample id {dup!r} appears more than once")
    T = d.get("T_measurement_base")
    return KinematicDataset(
        robot=robot,
        joints=np.array(joints),
        points=np.array(points),
        T_measurement_base=np.eye(4) if T is None else _matrix(T, "T_measurement_base"),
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
        "T_measurement_base": dataset.T_measurement_base.tolist(),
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
        "T_measurement_base": result.T_measurement_base.tolist(),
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


def result_from_dict(d: Any, source: str = "kinematic result") -> KinematicResult:
    """Read a calbench/kinematic-result@1 document."""
    check_format(d, RESULT_FORMAT, "kinematic result", source)
    missing = [k for k in ("variant", "robot", "T_measurement_base", "fit") if k not in d]
    if missing:
        raise InvalidInputError(f"{source}: the result has no {', '.join(map(repr, missing))}")
    if d["variant"] not in VARIANTS:
        raise InvalidInputError(
            f"{source}: unknown variant {d['variant']!r} (known: {', '.join(VARIANTS)})"
        )
    try:
        fit = FitSummary(float(d["fit"]["rms"]), float(d["fit"]["mean"]),
                         float(d["fit"]["max"]), int(d["fit"]["n"]))
        parameters = tuple(ParameterEstimate(str(p["name"]), float(p["nominal"]),
                                             float(p["estimate"]), float(p["std"]))
                           for p in d.get("parameters", []))
        samples = d.get("samples", [])
        residuals = np.array([s["residual"] for s in samples], dtype=np.float64).reshape(-1, 3)
        errors = np.array([s["error"] for s in samples], dtype=np.float64)
        evaluation = Evaluation(tuple(str(s["id"]) for s in samples), residuals, errors, fit)
        return KinematicResult(
            variant=str(d["variant"]),
            robot=robot_from_dict(d["robot"]),
            T_measurement_base=_matrix(d["T_measurement_base"], "T_measurement_base"),
            fit=fit,
            parameters=parameters,
            unidentifiable=tuple(str(n) for n in d.get("unidentifiable", [])),
            solve_seconds=float(d.get("solve_seconds", 0.0)),
            evaluation=evaluation,
            camera_chain=robot_from_dict(d["camera_chain"]) if d.get("camera_chain") else None,
            down_weighted=tuple(str(n) for n in d.get("down_weighted", [])),
            method=str(d.get("method", "lm")),
            loss=str(d.get("loss", "linear")),
        )
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"{source}: malformed result document ({exc})") from exc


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
