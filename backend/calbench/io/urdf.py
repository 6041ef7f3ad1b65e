"""URDF export of a calibrated arm: joints and links with the calibrated geometry.

URDF describes a tree of links joined by joints; a revolute joint turns its child by the
joint variable about `axis` after the fixed `origin` (xyz, then roll-pitch-yaw: R = Rz(yaw)
Ry(pitch) Rx(roll)). calbench's readings are the URDF joint variables; each joint's offset
(theta_offset, or the RV-M1's *_offset) is folded into the origin, since URDF has none.

- DH chains (FORMATS.md robot@1 type "dh"): A_i = P_i Rz(q_i) Q_i with P = Rz(theta_offset)
  and Q = Tz(d) Tx(a) Rx(alpha) (standard), or P = Tx(a) Rx(alpha) Rz(theta_offset) and
  Q = Tz(d) (modified). Joint i's origin is Q_{i-1} P_i (Q_0 = I), axis z; a fixed joint
  with origin Q_n gives the link `{prefix}link{n}` whose frame is the last link's (T_b_n);
  a fixed joint at the tool point gives `{prefix}tool`.
- The RV-M1 (robot/rvm1.py): waist about y, shoulder about x, elbow about -x, wrist pitch
  about x (links L1, L2, L3 along the local y), wrist roll about the grip (z of the gripper
  frame link_transforms returns, `{prefix}link5`); `{prefix}tool` is the grip centre.
- The kiwifruit arm's four-bar linkages are closed loops, which a URDF tree cannot express
  (a mimic joint is linear; the calibrated linkage is not): refused with an InvalidInputError.

With `T_root_base`, a root link (`root`, for example the measurement frame of a kinematic
result, T_measurement_base) carries the base through a fixed joint. Joints with finite limits
are "revolute" with those limits, the others "continuous". Numbers are written with 17
significant digits, so the file reproduces calbench's forward kinematics to ~1e-15 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import check_transform, from_R_t
from calbench.io._document import write_bytes_atomic
from calbench.robot.dh import DHChain
from calbench.robot.kiwifruit import KiwifruitArm
from calbench.robot.model import ArmModel
from calbench.robot.rvm1 import RVM1Arm

__all__ = ["UrdfJoint", "arm_joints", "rpy_from_matrix", "urdf_string", "write_urdf"]

_EFFORT, _VELOCITY = 100.0, 1.0  # URDF requires them on a limit; calbench knows neither


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint: name, parent and child link, origin (4, 4) in the parent's frame,
    axis (3,) in the child's frame (None for a fixed joint), limits in rad (inf: none)."""

    name: str
    parent: str
    child: str
    origin: NDArray[np.float64]
    axis: tuple[float, float, float] | None = None
    lower: float = -math.inf
    upper: float = math.inf


def _rot(axis: str, angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    R = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]], "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
         "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
    return from_R_t(np.array(R, dtype=np.float64), np.zeros(3))


def _trans(x: float, y: float, z: float) -> NDArray[np.float64]:
    return from_R_t(np.eye(3), np.array([x, y, z], dtype=np.float64))


def rpy_from_matrix(R: NDArray[np.float64]) -> tuple[float, float, float]:
    """URDF (roll, pitch, yaw) rad with R = Rz(yaw) Ry(pitch) Rx(roll), R (3, 3); at
    pitch = +-90 deg (gimbal lock) yaw is 0 and roll takes the whole turn."""
    cos_pitch = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cos_pitch)
    if cos_pitch > 1e-12:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0


def _dh_joints(chain: DHChain, prefix: str, base: str) -> list[UrdfJoint]:
    out, Q_prev, parent = [], np.eye(4), base
    for i, j in enumerate(chain.joints):
        if chain.convention == "standard":
            P = _rot("z", j.theta_offset)
            Q = _trans(0, 0, j.d) @ _trans(j.a, 0, 0) @ _rot("x", j.alpha)
        else:
            P = _trans(j.a, 0, 0) @ _rot("x", j.alpha) @ _rot("z", j.theta_offset)
            Q = _trans(0, 0, j.d)
        child = f"{prefix}joint{i + 1}_link"
        out.append(UrdfJoint(j.name, parent, child, Q_prev @ P, (0.0, 0.0, 1.0), j.lower,
                             j.upper))
        Q_prev, parent = Q, child
    n = chain.n_joints
    out.append(UrdfJoint(f"{prefix}link{n}_fixed", parent, f"{prefix}link{n}", Q_prev))
    out.append(UrdfJoint(f"{prefix}tool_fixed", f"{prefix}link{n}", f"{prefix}tool",
                         _trans(*chain.tool)))
    return out


def _rvm1_joints(arm: RVM1Arm, prefix: str, base: str) -> list[UrdfJoint]:
    p = arm.parameter_dict
    # the gripper frame (link_transforms) in the wrist's: x, y, z = wrist z, x, y
    grip = from_R_t(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), np.zeros(3))
    rows = [  # origin in the parent, axis, the offset turning about it
        (np.eye(4), "y", (0.0, 1.0, 0.0), p["waist_offset"]),
        (np.eye(4), "x", (1.0, 0.0, 0.0), p["shoulder_offset"]),
        (_trans(0, p["L1"], 0), "x", (-1.0, 0.0, 0.0), -p["elbow_offset"]),
        (_trans(0, p["L2"], 0), "x", (1.0, 0.0, 0.0), p["wrist_pitch_offset"]),
        (_trans(0, p["L3"], 0) @ grip, "z", (0.0, 0.0, 1.0), p["wrist_roll_offset"]),
    ]
    out, parent = [], base
    for k, ((origin, about, axis, offset), name) in enumerate(
            zip(rows, arm.joint_names, strict=True)):
        child = f"{prefix}link{k + 1}"
        out.append(UrdfJoint(name, parent, child, origin @ _rot(about, offset), axis,
                             float(arm.lower[k]), float(arm.upper[k])))
        parent = child
    out.append(UrdfJoint(f"{prefix}tool_fixed", parent, f"{prefix}tool", np.eye(4)))
    return out


def arm_joints(model: ArmModel, *, prefix: str = "", base: str = "base_link",
               root: str | None = None, T_root_base: NDArray[np.float64] | None = None,
               ) -> list[UrdfJoint]:
    """The URDF joints of a DHChain or an RVM1Arm (module docstring), base to tool."""
    if isinstance(model, KiwifruitArm):
        raise InvalidInputError(
            f"{model.name!r}: the kiwifruit arm's four-bar linkages are closed loops, which "
            "URDF (a tree of links) cannot express; export it as calbench/robot@1 instead")
    if isinstance(model, DHChain):
        joints = _dh_joints(model, prefix, base)
    elif isinstance(model, RVM1Arm):
        joints = _rvm1_joints(model, prefix, base)
    else:
        raise InvalidInputError(f"no URDF export for a {type(model).__name__}")
    if T_root_base is not None:
        if root is None:
            raise InvalidInputError("a root link needs a name (root=...)")
        T = check_transform(T_root_base, "T_root_base")
        joints.insert(0, UrdfJoint(f"{prefix}{base}_fixed", root, base, T))
    return joints


def _num(v: float) -> str:
    return repr(float(v)) if v != 0.0 else "0"


def urdf_string(model: ArmModel, *, name: str | None = None, **kwargs) -> str:
    """The URDF document (UTF-8 text) of the arm; kwargs as arm_joints."""
    joints = arm_joints(model, **kwargs)
    links = list(dict.fromkeys(x for j in joints for x in (j.parent, j.child)))
    lines = ['<?xml version="1.0"?>',
             f"<!-- {model.name}: calibrated geometry exported by calbench; m, rad -->",
             f"<robot name={quoteattr(name or model.name)}>"]
    lines += [f"  <link name={quoteattr(link)}/>" for link in links]
    for j in joints:
        xyz = " ".join(_num(v) for v in j.origin[:3, 3])
        rpy = " ".join(_num(v) for v in rpy_from_matrix(j.origin[:3, :3]))
        limited = math.isfinite(j.lower) and math.isfinite(j.upper)
        kind = "fixed" if j.axis is None else ("revolute" if limited else "continuous")
        lines.append(f"  <joint name={quoteattr(j.name)} type=\"{kind}\">")
        lines.append(f"    <parent link={quoteattr(j.parent)}/>")
        lines.append(f"    <child link={quoteattr(j.child)}/>")
        lines.append(f"    <origin xyz=\"{xyz}\" rpy=\"{rpy}\"/>")
        if j.axis is not None:
            lines.append(f"    <axis xyz=\"{' '.join(_num(v) for v in j.axis)}\"/>")
        if kind == "revolute":
            lines.append(f"    <limit lower=\"{_num(j.lower)}\" upper=\"{_num(j.upper)}\" "
                         f"effort=\"{_EFFORT:g}\" velocity=\"{_VELOCITY:g}\"/>")
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_urdf(path: str | Path, model: ArmModel, **kwargs) -> None:
    """Write the arm's URDF to path, atomically; kwargs as urdf_string."""
    write_bytes_atomic(path, urdf_string(model, **kwargs).encode("utf-8"))
