"""Denavit-Hartenberg serial chains: forward kinematics, Jacobians, inverse kinematics.

Conventions (FORMATS.md, calbench/robot@1), with q_i the joint reading in rad:

    standard:  A_i = Rz(q_i + theta_offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
    modified:  A_i = Tx(a_i) Rx(alpha_i) Rz(q_i + theta_offset_i) Tz(d_i)   (seed 001)

    T_b_n = A_1 A_2 ... A_n,   tool point x_b = T_b_n @ [tool, 1]   (seed 001 Eq. for P_c,i).

Parameter vector (P = 4 n + 3): for each joint i in order "joints[i].theta_offset",
"joints[i].d", "joints[i].a", "joints[i].alpha", then "tool[0]", "tool[1]", "tool[2]".

Forward kinematics is vectorised over N configurations as a structure of arrays: the rotation
is held as three column blocks of shape (3, N), the constant twist Rx(alpha) is applied to all
of them by one small matrix product, and only the joint rotation Rz(q) costs per-row work.

Parameter Jacobian (analytic, all axes and origins in the base frame; x is the tool point):
  modified, frame i-1 -> i:  d/da = x_{i-1},  d/dalpha = x_{i-1} x (x - o_{i-1}),
                             d/dtheta = z_i x (x - o_i),  d/dd = z_i;
  standard:                  d/dtheta = z_{i-1} x (x - o_{i-1}),  d/dd = z_{i-1},
                             d/da = x_i,  d/dalpha = x_i x (x - o_i);
  d/dtool = R_b_n.  The joint Jacobian is the theta column of every joint.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.robot.model import IKResult, as_joint_batch, as_point_batch

Convention = Literal["standard", "modified"]
_FIELDS = ("theta_offset", "d", "a", "alpha")


@dataclass(frozen=True)
class DHJoint:
    """One revolute joint: DH parameters (m, rad) and joint limits (rad, inf = unlimited)."""

    name: str
    theta_offset: float
    d: float
    a: float
    alpha: float
    lower: float = -np.inf
    upper: float = np.inf

    def __post_init__(self) -> None:
        values = [self.theta_offset, self.d, self.a, self.alpha]
        if not np.all(np.isfinite(values)):
            raise InvalidInputError(f"joint '{self.name}': DH parameters must be finite")
        if np.isnan(self.lower) or np.isnan(self.upper) or self.lower > self.upper:
            raise InvalidInputError(
                f"joint '{self.name}': limits [{self.lower}, {self.upper}] rad are not an interval"
            )


@dataclass(frozen=True, eq=False)
class _Frames:
    """Frames 0..n of a chain for N configurations: rot (n+1, N, 3, 3) the rotations R_b_k,
    org (n+1, N, 3) the origins, tool (N, 3) the tool point, all in the base frame."""

    rot: NDArray[np.float64]
    org: NDArray[np.float64]
    tool: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DHChain:
    """A serial chain of revolute DH joints with a tool point in the last link's frame.

    joints: the DH rows, base to tip; convention: "standard" or "modified" (see module
    docstring); tool: (3,) metres in the last link's frame (the marker or sphere centre).
    Implements calbench.robot.model.KinematicArm.
    """

    name: str
    joints: tuple[DHJoint, ...]
    convention: Convention = "modified"
    tool: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    _table: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.convention not in ("standard", "modified"):
            raise InvalidInputError(
                f"DH convention must be 'standard' or 'modified', got {self.convention!r}"
            )
        joints = tuple(self.joints)
        if not joints:
            raise InvalidInputError(f"chain '{self.name}' has no joints")
        tool = np.array(self.tool, dtype=np.float64).reshape(-1)
        if tool.shape != (3,) or not np.all(np.isfinite(tool)):
            raise InvalidInputError(f"chain '{self.name}': tool must be 3 finite numbers (m)")
        tool.setflags(write=False)
        table = np.array([[getattr(j, f) for f in _FIELDS] for j in joints], dtype=np.float64)
        table.setflags(write=False)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "tool", tool)
        object.__setattr__(self, "_table", table)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DHChain):
            return NotImplemented
        return (
            self.name == other.name
            and self.joints == other.joints
            and self.convention == other.convention
            and bool(np.array_equal(self.tool, other.tool))
        )

    __hash__ = None  # type: ignore[assignment]

    # --- the ArmModel description -------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> NDArray[np.float64]:
        return np.array([j.lower for j in self.joints], dtype=np.float64)

    @property
    def upper(self) -> NDArray[np.float64]:
        return np.array([j.upper for j in self.joints], dtype=np.float64)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        names = [f"joints[{i}].{f}" for i in range(self.n_joints) for f in _FIELDS]
        return (*names, "tool[0]", "tool[1]", "tool[2]")

    @property
    def parameters(self) -> NDArray[np.float64]:
        return np.concatenate([self._table.reshape(-1), self.tool])

    @property
    def offset_parameter_indices(self) -> NDArray[np.int64]:
        return np.arange(self.n_joints, dtype=np.int64) * 4

    def with_parameters(self, parameters: ArrayLike) -> DHChain:
        """A copy with the parameter vector (P,) replaced (order of parameter_names)."""
        p = np.asarray(parameters, dtype=np.float64).reshape(-1)
        if p.shape != (4 * self.n_joints + 3,):
            raise InvalidInputError(
                f"chain '{self.name}' has {4 * self.n_joints + 3} parameters, got {p.size}"
            )
        rows = p[:-3].reshape(self.n_joints, 4)
        # mypy matches the **-unpacked float values against every field, `name: str` included
        joints = tuple(
            replace(j, **{f: float(v) for f, v in zip(_FIELDS, row, strict=True)})  # type: ignore[arg-type]
            for j, row in zip(self.joints, rows, strict=True)
        )
        return replace(self, joints=joints, tool=p[-3:].copy())

    def with_joint_limits(self, lower: Sequence[float], upper: Sequence[float]) -> DHChain:
        """A copy with new joint limits (n,) rad."""
        joints = tuple(
            replace(j, lower=float(lo), upper=float(hi))
            for j, lo, hi in zip(self.joints, lower, upper, strict=True)
        )
        return replace(self, joints=joints)

    # --- forward kinematics -------------------------------------------------------------------
    def _sweep(self, q: NDArray[np.float64], keep: bool) -> _Frames:
        """Compose the chain for q (N, n); keep all frames (Jacobian) or only the last."""
        n_cfg = q.shape[0]
        spin = _unit_phasors(q.T + self._table[:, :1])
        rot = np.broadcast_to(np.eye(3), (n_cfg, 3, 3))
        org = np.zeros((n_cfg, 3))
        rots, orgs = [rot], [org]
        modified = self.convention == "modified"
        for i, (_, d, a, alpha) in enumerate(self._table):
            ca, sa = np.cos(alpha), np.sin(alpha)
            twist = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
            if modified:
                if a != 0.0:
                    org = org + a * rot[:, :, 0]
                rot = (rot.reshape(-1, 3) @ twist).reshape(n_cfg, 3, 3)
                _rotate_z_inplace(rot, spin[i])
                if d != 0.0:
                    org = org + d * rot[:, :, 2]
            else:
                if d != 0.0:
                    org = org + d * rot[:, :, 2]
                rot = rot.copy()
                _rotate_z_inplace(rot, spin[i])
                if a != 0.0:
                    org = org + a * rot[:, :, 0]
                rot = (rot.reshape(-1, 3) @ twist).reshape(n_cfg, 3, 3)
            if keep:
                rots.append(rot)
                orgs.append(org)
        tool = org + rot @ self.tool
        if keep:
            return _Frames(np.stack(rots), np.stack(orgs), tool)
        return _Frames(rot[None], org[None], tool)

    def link_transforms(self, q: ArrayLike) -> NDArray[np.float64]:
        """T_b_n, the last link's pose in the base frame, (N, 4, 4), for joints q (N, n) rad."""
        frames = self._sweep(as_joint_batch(q, self.n_joints), keep=False)
        return _to_matrices(frames.rot[0], frames.org[0])

    def frame_transforms(self, q: ArrayLike) -> NDArray[np.float64]:
        """T_b_k of every frame k = 0..n, (n+1, N, 4, 4), frame 0 being the base."""
        frames = self._sweep(as_joint_batch(q, self.n_joints), keep=True)
        return np.stack([_to_matrices(r, o) for r, o in zip(frames.rot, frames.org, strict=True)])

    def tool_points(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool point in the base frame, (N, 3) metres, for joints q (N, n) rad."""
        return self._sweep(as_joint_batch(q, self.n_joints), keep=False).tool

    # --- Jacobians ----------------------------------------------------------------------------
    def tool_jacobian_joints(self, q: ArrayLike) -> NDArray[np.float64]:
        """d tool_point / d q, (N, 3, n) metres per rad, in the base frame."""
        frames = self._sweep(as_joint_batch(q, self.n_joints), keep=True)
        return self._theta_columns(frames)

    def tool_jacobian_parameters(self, q: ArrayLike) -> NDArray[np.float64]:
        """d tool_point / d parameters, (N, 3, P), in the base frame (module docstring)."""
        frames = self._sweep(as_joint_batch(q, self.n_joints), keep=True)
        return self._parameter_columns(frames)

    def tool_points_and_jacobian_joints(
        self, q: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tool points (N, 3) and joint Jacobian (N, 3, n) from one sweep (for solvers)."""
        frames = self._sweep(as_joint_batch(q, self.n_joints), keep=True)
        return frames.tool, self._theta_columns(frames)

    def _joint_axes(self, frames: _Frames) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Rotation axis z and a point on it, (n, N, 3) each, of every joint."""
        if self.convention == "modified":
            return frames.rot[1:, :, :, 2], frames.org[1:]
        return frames.rot[:-1, :, :, 2], frames.org[:-1]

    def _theta_columns(self, frames: _Frames) -> NDArray[np.float64]:
        """d tool / d theta of every joint, (N, 3, n)."""
        z, o = self._joint_axes(frames)
        return np.cross(z, frames.tool[None] - o).transpose(1, 2, 0)

    def _parameter_columns(self, frames: _Frames) -> NDArray[np.float64]:
        """d tool / d parameters, (N, 3, 4 n + 3), columns in parameter_names order."""
        n, n_cfg = self.n_joints, frames.tool.shape[0]
        out = np.empty((n_cfg, 3, 4 * n + 3))
        z, oz = self._joint_axes(frames)
        if self.convention == "modified":
            x, ox = frames.rot[:-1, :, :, 0], frames.org[:-1]
        else:
            x, ox = frames.rot[1:, :, :, 0], frames.org[1:]
        lever = frames.tool[None]
        out[:, :, 0 : 4 * n : 4] = np.cross(z, lever - oz).transpose(1, 2, 0)
        out[:, :, 1 : 4 * n : 4] = z.transpose(1, 2, 0)
        out[:, :, 2 : 4 * n : 4] = x.transpose(1, 2, 0)
        out[:, :, 3 : 4 * n : 4] = np.cross(x, lever - ox).transpose(1, 2, 0)
        out[:, :, 4 * n :] = frames.rot[-1]
        return out

    # --- inverse kinematics -------------------------------------------------------------------
    @property
    def reach(self) -> float:
        """An upper bound of the tool point's distance from the base origin, metres."""
        return float(
            np.hypot(self._table[:, 1], self._table[:, 2]).sum() + np.linalg.norm(self.tool)
        )

    def inverse_kinematics(
        self,
        points_b: ArrayLike,
        q0: ArrayLike | None = None,
        *,
        tol: float = 1e-6,
        max_iter: int = 200,
        restarts: int = 8,
    ) -> IKResult:
        """Joints (N, n) rad that put the tool point at points_b (N, 3) m, inside the limits.

        Damped least squares on the position with projected steps (a joint at a limit that the
        step would push further out is frozen for that step), from q0 (N, n) or the middle of
        the limits, plus seeded random restarts inside the limits. Success when the residual
        is below tol metres; otherwise the reason names the reach or the joints at a limit.
        """
        targets = as_point_batch(points_b, "points_b")
        start = None if q0 is None else as_joint_batch(q0, self.n_joints, "q0")
        return _solve_position_ik(self, targets, start, tol, max_iter, restarts)

    def reachability(self, points_b: ArrayLike) -> tuple[NDArray[np.bool_], tuple[str | None, ...]]:
        """Whether each point (N, 3) m in the base frame is reachable, with the reason if not."""
        result = self.inverse_kinematics(points_b)
        return result.success, result.reasons


def _unit_phasors(theta: NDArray[np.float64]) -> NDArray[np.complex128]:
    """exp(-i theta) for an array of angles, from one tangent of the half angle.

    With t = tan(theta / 2): cos = (1 - t^2) / (1 + t^2), sin = 2 t / (1 + t^2); one tan is
    about twice as fast as a cos and a sin, and exact to rounding (t stays finite in float64).
    """
    t = np.tan(0.5 * theta)
    t2 = t * t
    scale = 1.0 / (1.0 + t2)
    out = np.empty(theta.shape, dtype=np.complex128)
    out.real = (1.0 - t2) * scale
    out.imag = -2.0 * t * scale
    return out


def _rotate_z_inplace(rot: NDArray[np.float64], phasor: NDArray[np.complex128]) -> None:
    """rot (N, 3, 3) <- rot @ Rz(theta) with phasor = exp(-i theta) (N,).

    Columns 0 and 1 of each row, read as one complex number c0 + i c1, turn by exp(-i theta).
    """
    pairs = rot[:, :, :2].view(np.complex128)[:, :, 0]
    pairs *= phasor[:, None]


def _to_matrices(rot: NDArray[np.float64], org: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 3, 3) rotations and (N, 3) origins -> (N, 4, 4) transforms."""
    out = np.zeros((org.shape[0], 4, 4))
    out[:, :3, :3] = rot
    out[:, :3, 3] = org
    out[:, 3, 3] = 1.0
    return out


def _solve_position_ik(
    chain: DHChain,
    targets: NDArray[np.float64],
    q0: NDArray[np.float64] | None,
    tol: float,
    max_iter: int,
    restarts: int,
) -> IKResult:
    """Batched damped least squares over N targets x K starts; keep each target's best."""
    n_pts, n = targets.shape[0], chain.n_joints
    lo, hi = chain.lower, chain.upper
    box_lo, box_hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    box_lo, box_hi = np.minimum(box_lo, hi), np.maximum(box_hi, lo)
    first = (
        np.clip(q0, lo, hi) if q0 is not None else np.broadcast_to(np.clip(0.0, lo, hi), (n_pts, n))
    )
    rng = np.random.default_rng(0)
    extra = rng.uniform(box_lo, box_hi, size=(max(restarts - 1, 0), n_pts, n))
    q = np.concatenate([first[None], extra]).reshape(-1, n)
    goal = np.tile(targets, (q.shape[0] // n_pts, 1))
    damping2 = (1e-3 * max(chain.reach, 1e-3)) ** 2
    for _ in range(max_iter):
        x, jac = chain.tool_points_and_jacobian_joints(q)
        err = goal - x
        dist = np.linalg.norm(err, axis=1)
        if np.all((dist.reshape(-1, n_pts) < tol).any(axis=0)):
            break
        step = _dls_step(jac, err, damping2)
        frozen = ((q <= lo) & (step < 0)) | ((q >= hi) & (step > 0))
        if frozen.any():
            step = _dls_step(jac * ~frozen[:, None, :], err, damping2)
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        step *= np.minimum(1.0, 0.5 / np.maximum(norm, 1e-300))
        q = np.clip(q + step * (dist >= tol)[:, None], lo, hi)
    residual = np.linalg.norm(goal - chain.tool_points(q), axis=1).reshape(-1, n_pts)
    best = residual.argmin(axis=0)
    q_best = q.reshape(-1, n_pts, n)[best, np.arange(n_pts)]
    res_best = residual[best, np.arange(n_pts)]
    success = res_best < tol
    reasons = tuple(
        None if ok else _ik_failure(chain, t, qb, r)
        for ok, t, qb, r in zip(success, targets, q_best, res_best, strict=True)
    )
    return IKResult(q_best, success, res_best, reasons)


def _dls_step(
    jac: NDArray[np.float64], err: NDArray[np.float64], damping2: float
) -> NDArray[np.float64]:
    """dq = J^T (J J^T + lambda^2 I)^-1 e for (M, 3, n) Jacobians and (M, 3) errors."""
    jjt = jac @ jac.transpose(0, 2, 1) + damping2 * np.eye(3)
    return (jac.transpose(0, 2, 1) @ np.linalg.solve(jjt, err[:, :, None]))[:, :, 0]


def _ik_failure(
    chain: DHChain, target: NDArray[np.float64], q: NDArray[np.float64], residual: float
) -> str:
    """A sentence saying why a target was not reached: the reach, or the joints at a limit."""
    distance = float(np.linalg.norm(target))
    if distance > chain.reach:
        return (
            f"point is {1e3 * distance:.0f} mm from the base, beyond the "
            f"{1e3 * chain.reach:.0f} mm reach of '{chain.name}'"
        )
    tight = 1e-6
    at_limit = [
        f"{name} at its {'lower' if v <= lo + tight else 'upper'} limit "
        f"{np.degrees(lo if v <= lo + tight else hi):.1f} deg"
        for name, v, lo, hi in zip(chain.joint_names, q, chain.lower, chain.upper, strict=True)
        if v <= lo + tight or v >= hi - tight
    ]
    where = "; " + ", ".join(at_limit) if at_limit else ""
    return f"closest reachable tool point is {1e3 * residual:.1f} mm from the target{where}"
