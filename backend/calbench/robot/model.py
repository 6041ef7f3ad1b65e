"""The interface every arm model offers to the solvers.

An arm model maps joint readings q (N, n_joints) in rad to the tool point in the base frame
(N, 3) in metres, through a vector of named geometric parameters that a calibration can free.
Models are immutable: `with_parameters` returns a new model.

Besides the protocol this module holds what every model shares: the batch check of joint
arrays, the joint-limit check that names the offending joint, and the result of an inverse
kinematics solve.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError, LimitError


@runtime_checkable
class ArmModel(Protocol):
    """An arm whose tool position depends on joints and on named geometric parameters.

    parameter_names: names as FORMATS.md writes them ("joints[2].d", "tool[0]", "l1", ...);
    parameters: (P,) values in SI units, in the order of parameter_names;
    lower, upper: (n_joints,) joint limits in rad (-inf/inf where unlimited).
    """

    name: str
    joint_names: Sequence[str]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @property
    def parameter_names(self) -> tuple[str, ...]: ...

    @property
    def parameters(self) -> NDArray[np.float64]: ...

    @property
    def offset_parameter_indices(self) -> NDArray[np.int64]:
        """Indices of the joint-offset parameters (the 'offsets' / 'daily' variant)."""
        ...

    def with_parameters(self, parameters: NDArray[np.float64]) -> ArmModel: ...

    def tool_points(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tool point in the base frame, (N, 3) metres, for joints q (N, n_joints) rad."""
        ...

    def tool_jacobian_parameters(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """d tool_point / d parameters, (N, 3, P), in the base frame."""
        ...

    def link_transforms(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pose of the last link in the base frame, T_b_n, (N, 4, 4)."""
        ...


@runtime_checkable
class KinematicArm(ArmModel, Protocol):
    """An ArmModel that also offers joint Jacobians and inverse kinematics (all calbench arms)."""

    @property
    def n_joints(self) -> int: ...

    def tool_jacobian_joints(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """d tool_point / d q, (N, 3, n_joints), in the base frame."""
        ...

    def inverse_kinematics(
        self, points_b: NDArray[np.float64], q0: NDArray[np.float64] | None = None
    ) -> IKResult:
        """Joints that put the tool point at points_b (N, 3) metres in the base frame."""
        ...


@dataclass(frozen=True, eq=False)
class IKResult:
    """Inverse kinematics of N target points.

    q: (N, n_joints) rad, the best joints found (inside the limits); success: (N,) bool;
    residual: (N,) metres, distance from the reached tool point to the target;
    reasons: N entries, None where it succeeded, else a sentence naming what failed
    (the joint and its limit, or the reach).
    """

    q: NDArray[np.float64]
    success: NDArray[np.bool_]
    residual: NDArray[np.float64]
    reasons: tuple[str | None, ...]

    def raise_for_failure(self) -> None:
        """Raise LimitError with the first failure's reason, if any target failed."""
        for i, reason in enumerate(self.reasons):
            if reason is not None:
                raise LimitError(f"target {i}: {reason}")


def as_joint_batch(q: ArrayLike, n_joints: int, name: str = "q") -> NDArray[np.float64]:
    """Joint readings as a float (N, n_joints) array; (n_joints,) is read as N = 1.

    Raises InvalidInputError naming the expected shape, or NaN/inf entries.
    """
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n_joints:
        raise InvalidInputError(
            f"{name} must have shape (N, {n_joints}) (one column per joint), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr


def as_point_batch(points: ArrayLike, name: str = "points") -> NDArray[np.float64]:
    """Points as a float (N, 3) array; (3,) is read as N = 1. InvalidInputError otherwise."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidInputError(f"{name} must have shape (N, 3) metres, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr


def limit_violation(
    q: NDArray[np.float64],
    joint_names: Sequence[str],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    tol: float = 1e-9,
) -> str | None:
    """The first joint of one configuration q (n,) outside its limits, as a sentence, or None.

    Example: "elbow would need 73.2 deg, outside [-110.0, 0.0] deg".
    """
    for name, value, lo, hi in zip(joint_names, q, lower, upper, strict=True):
        if not (lo - tol <= value <= hi + tol):
            return (
                f"{name} would need {np.degrees(value):.1f} deg, outside "
                f"[{np.degrees(lo):.1f}, {np.degrees(hi):.1f}] deg"
            )
    return None


def check_joint_limits(model: ArmModel, q: ArrayLike) -> NDArray[np.float64]:
    """Validate joints q (N, n) rad against the model's limits; return them as (N, n).

    Raises LimitError naming the first configuration and joint outside its limits.
    """
    batch = as_joint_batch(q, len(model.joint_names))
    for i, row in enumerate(batch):
        reason = limit_violation(row, model.joint_names, model.lower, model.upper)
        if reason is not None:
            prefix = f"configuration {i}: " if len(batch) > 1 else ""
            raise LimitError(prefix + reason)
    return batch
