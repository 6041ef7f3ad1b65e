"""calbench/robot@1: arm models <-> JSON documents (docs/formats.md).

Three types: "dh" (DHChain: convention, joints with DH parameters and limits, tool), and the
named-parameter types "kiwifruit-fourbar" (KiwifruitArm) and "rvm1" (RVM1Arm), which carry
"parameters": {name: value} (names in calbench.robot.kiwifruit / calbench.robot.rvm1) and
"joints" with names and limits only. SI units (m, rad). Absent limits (or null) mean unlimited
and infinite limits are written as absent. A document without "type" is read as "dh".
Readers refuse the implausible too (io/checks.py): a length beyond 100 m, an angle or a limit
beyond three turns, two joints of one name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from calbench.errors import InvalidInputError
from calbench.io._document import check_format, read_document, write_document
from calbench.io.checks import check_angle, check_length
from calbench.robot import kiwifruit, rvm1
from calbench.robot.dh import DHChain, DHJoint
from calbench.robot.kiwifruit import KiwifruitArm
from calbench.robot.model import ArmModel
from calbench.robot.rvm1 import RVM1Arm

FORMAT = "calbench/robot@1"
_NAMED_TYPES: dict[str, tuple[type, tuple[str, ...], int]] = {
    "kiwifruit-fourbar": (KiwifruitArm, kiwifruit.PARAMETER_NAMES, 3),
    "rvm1": (RVM1Arm, rvm1.PARAMETER_NAMES, 5),
}


def robot_to_dict(model: ArmModel) -> dict[str, Any]:
    """A calbench/robot@1 document (JSON-ready dict) of a DHChain, KiwifruitArm or RVM1Arm."""
    doc: dict[str, Any] = {"format": FORMAT, "name": model.name}
    if isinstance(model, DHChain):
        doc["type"] = "dh"
        doc["convention"] = model.convention
        doc["joints"] = [
            {"name": j.name, "theta_offset": j.theta_offset, "d": j.d, "a": j.a, "alpha": j.alpha}
            | _limits_to_dict(j.lower, j.upper)
            for j in model.joints
        ]
        doc["tool"] = [float(v) for v in model.tool]
        return doc
    for type_name, (cls, names, _) in _NAMED_TYPES.items():
        if isinstance(model, cls):
            doc["type"] = type_name
            values = model.parameters
            doc["parameters"] = {n: float(v) for n, v in zip(names, values, strict=True)}
            doc["joints"] = [
                {"name": n} | _limits_to_dict(lo, hi)
                for n, lo, hi in zip(model.joint_names, model.lower, model.upper, strict=True)
            ]
            return doc
    raise InvalidInputError(f"cannot write a {type(model).__name__} as {FORMAT}")


def robot_from_dict(doc: Mapping[str, Any]) -> ArmModel:
    """The arm model of a calbench/robot@1 document; InvalidInputError naming what is wrong."""
    check_format(doc, FORMAT, "robot")
    name = doc.get("name", "robot")
    if not isinstance(name, str):
        raise InvalidInputError("robot 'name' must be a string")
    kind = doc.get("type", "dh")
    if not isinstance(kind, str):
        raise InvalidInputError(f"robot '{name}': 'type' must be a name, got {kind!r}")
    joints = doc.get("joints")
    if not isinstance(joints, list) or not joints:
        raise InvalidInputError(f"robot '{name}': 'joints' must be a non-empty list")
    for i, joint in enumerate(joints):
        if not isinstance(joint, Mapping):
            raise InvalidInputError(f"robot '{name}': joints[{i}] must be an object")
    if kind == "dh":
        return _dh_from_dict(name, doc, joints)
    if kind in _NAMED_TYPES:
        return _named_from_dict(name, kind, doc, joints)
    known = ", ".join(["dh", *_NAMED_TYPES])
    raise InvalidInputError(f"robot '{name}': unknown type {kind!r} (known: {known})")


def read_robot(path: str | Path) -> ArmModel:
    """Read a calbench/robot@1 JSON file; InvalidInputError naming the file on any problem."""
    return read_document(path, "robot", robot_from_dict)


def write_robot(path: str | Path, model: ArmModel) -> None:
    """Write the model as a calbench/robot@1 JSON file (indented, UTF-8, atomically)."""
    write_document(path, robot_to_dict(model))


def _limits_to_dict(lower: float, upper: float) -> dict[str, float]:
    out = {}
    if math.isfinite(lower):
        out["lower"] = float(lower)
    if math.isfinite(upper):
        out["upper"] = float(upper)
    return out


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidInputError(f"{where} must be a number, got {value!r}")
    if isinstance(value, int) and abs(value) > 1e300:  # float() of it would overflow
        raise InvalidInputError(f"{where} must be finite, got a number of {len(str(value))} digits")
    if not math.isfinite(value):
        raise InvalidInputError(f"{where} must be finite, got {value!r}")
    return float(value)


def _length(value: Any, where: str) -> float:
    return check_length(_number(value, where), where)


def _angle(value: Any, where: str) -> float:
    return check_angle(_number(value, where), where)


def _limits(joint: Mapping[str, Any], where: str) -> tuple[float, float]:
    lower = joint.get("lower")
    upper = joint.get("upper")
    lo = -math.inf if lower is None else _angle(lower, f"{where}.lower")
    hi = math.inf if upper is None else _angle(upper, f"{where}.upper")
    if lo > hi:
        raise InvalidInputError(f"{where}: lower limit {lo} rad is above upper limit {hi} rad")
    return lo, hi


def _joint_name(joint: Mapping[str, Any], i: int, where: str, seen: set[str]) -> str:
    """The joint's name (joint1, joint2, ... by default), refused when an earlier joint has
    it: readings and limits are matched to joints by name."""
    name = joint.get("name", f"joint{i + 1}")
    if not isinstance(name, str):
        raise InvalidInputError(f"{where}.name must be a string")
    if name in seen:
        raise InvalidInputError(f"{where}.name: joint name {name!r} appears more than once")
    seen.add(name)
    return name


def _dh_from_dict(name: str, doc: Mapping[str, Any], joints: list) -> DHChain:
    convention = doc.get("convention")
    if convention not in ("standard", "modified"):
        raise InvalidInputError(
            f"robot '{name}': 'convention' must be 'standard' or 'modified', got {convention!r}"
        )
    rows = []
    seen: set[str] = set()
    for i, joint in enumerate(joints):
        where = f"robot '{name}' joints[{i}]"
        joint_name = _joint_name(joint, i, where, seen)
        missing = [k for k in ("theta_offset", "d", "a", "alpha") if k not in joint]
        if missing:
            raise InvalidInputError(f"{where} lacks {', '.join(missing)}")
        values = [(_angle if k in ("theta_offset", "alpha") else _length)(joint[k], f"{where}.{k}")
                  for k in ("theta_offset", "d", "a", "alpha")]
        rows.append(DHJoint(joint_name, *values, *_limits(joint, where)))
    tool = doc.get("tool", [0.0, 0.0, 0.0])
    if not isinstance(tool, list) or len(tool) != 3:
        raise InvalidInputError(f"robot '{name}': 'tool' must be 3 numbers (m), got {tool!r}")
    tool_xyz = np.array([_length(v, f"robot '{name}' tool[{k}]") for k, v in enumerate(tool)])
    return DHChain(name, tuple(rows), convention, tool_xyz)


def _named_from_dict(name: str, kind: str, doc: Mapping[str, Any], joints: list) -> ArmModel:
    cls, names, n_joints = _NAMED_TYPES[kind]
    if len(joints) != n_joints:
        raise InvalidInputError(
            f"robot '{name}': type {kind} has {n_joints} joints, the document lists {len(joints)}"
        )
    params = doc.get("parameters")
    if not isinstance(params, Mapping):
        raise InvalidInputError(f"robot '{name}': type {kind} needs a 'parameters' object")
    missing = [n for n in names if n not in params]
    if missing:
        raise InvalidInputError(f"robot '{name}': 'parameters' lacks {', '.join(missing)}")
    # the named types' parameters are lengths (m) but for the encoder zeros, *_offset (rad)
    values = np.array([(_angle if n.endswith("_offset") else _length)(
        params[n], f"robot '{name}' parameters.{n}") for n in names])
    where = [f"robot '{name}' joints[{i}]" for i in range(n_joints)]
    seen: set[str] = set()
    joint_names = tuple(
        _joint_name(j, i, w, seen) for i, (j, w) in enumerate(zip(joints, where, strict=True))
    )
    limits = np.array([_limits(j, w) for j, w in zip(joints, where, strict=True)])
    return cls(name, values, limits[:, 0], limits[:, 1], joint_names)
