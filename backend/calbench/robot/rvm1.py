"""The Mitsubishi Movemaster RV-M1 of seed 002: 5 revolute joints, geometric inverse kinematics.

Base frame (the seed's Fig. 6): origin at the shoulder (joint 2) on the waist axis, y up, z
forward at waist 0, x = y cross z; the waist turns z towards x. Seed angles (Eq. 4-10), from
the joint readings q (rad) and the encoder offsets:

    theta1 = waist + waist_offset                   (about y; Eq. 7: tan theta1 = x / z)
    theta2 = shoulder + shoulder_offset             (upper arm from the vertical, forward > 0)
    theta3 = -(elbow + elbow_offset)                (bend of the forearm, Eq. 8; elbow <= 0)
    theta4 = wrist_pitch + wrist_pitch_offset       (Eq. 10)
    wrist_roll + wrist_roll_offset turns the gripper about its own axis (no effect on the point)

The grip centre: with a = theta2, b = a + theta3, c = b + theta4 (angles from the vertical),
rho = L1 sin a + L2 sin b + L3 sin c, Q = (rho sin theta1, L1 cos a + L2 cos b + L3 cos c,
rho cos theta1). theta6 = pi/2 - c is the grip's angle above the horizontal.

Parameters (FORMATS.md "parameters" of type "rvm1"), m and rad: L1 (upper arm), L2 (forearm),
L3 (wrist pitch axis to grip centre), waist_offset, shoulder_offset, elbow_offset,
wrist_pitch_offset, wrist_roll_offset. The seed gives no lengths: the presets take 250 and 160
mm for the upper arm and forearm and L3 = 147 mm so that L1 + L2 + L3 is the seed's 557 mm
reach with a horizontal grip.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.robot.model import IKResult, as_joint_batch, as_point_batch, limit_violation
from calbench.robot.named import NamedParameterArm

PARAMETER_NAMES = (
    "L1", "L2", "L3",
    "waist_offset", "shoulder_offset", "elbow_offset", "wrist_pitch_offset", "wrist_roll_offset",
)  # fmt: skip
JOINT_NAMES = ("waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll")


@dataclass(frozen=True, eq=False)
class RVM1Arm(NamedParameterArm):
    """The RV-M1 (module docstring); values (8,) in the order of PARAMETER_NAMES; lower,
    upper: (5,) joint limits in rad. Implements calbench.robot.model.KinematicArm."""

    PARAMETER_NAMES: ClassVar[tuple[str, ...]] = PARAMETER_NAMES
    N_JOINTS: ClassVar[int] = 5
    KIND: ClassVar[str] = "RV-M1"

    joint_names: tuple[str, ...] = JOINT_NAMES

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "joint_names", tuple(self.joint_names))

    def _check_values(self, values: NDArray[np.float64]) -> None:
        if np.any(values[:3] <= 0):
            raise InvalidInputError(f"RV-M1 '{self.name}' needs positive lengths L1, L2, L3")

    @property
    def offset_parameter_indices(self) -> NDArray[np.int64]:
        return np.arange(3, 8, dtype=np.int64)

    @property
    def reach(self) -> float:
        """L1 + L2 + L3, metres: the farthest grip centre from the shoulder."""
        return float(self.values[:3].sum())

    # --- forward model ------------------------------------------------------------------------
    def _angles(self, q: NDArray[np.float64]):
        """theta1 and the link angles a, b, c from the vertical, plus the roll, each (N,)."""
        off = self.values[3:]
        t1 = q[:, 0] + off[0]
        a = q[:, 1] + off[1]
        b = a - (q[:, 2] + off[2])
        c = b + q[:, 3] + off[3]
        return t1, a, b, c, q[:, 4] + off[4]

    def tool_points(self, q: ArrayLike) -> NDArray[np.float64]:
        """Grip centre (N, 3) metres in the base frame for readings q (N, 5) rad."""
        t1, a, b, c, _ = self._angles(as_joint_batch(q, 5))
        l1, l2, l3 = self.values[:3]
        rho = l1 * np.sin(a) + l2 * np.sin(b) + l3 * np.sin(c)
        height = l1 * np.cos(a) + l2 * np.cos(b) + l3 * np.cos(c)
        return np.stack([rho * np.sin(t1), height, rho * np.cos(t1)], axis=1)

    def link_transforms(self, q: ArrayLike) -> NDArray[np.float64]:
        """Gripper frame T_b_n (N, 4, 4): origin at the grip centre, z along the grip, turned
        by the wrist roll about it."""
        batch = as_joint_batch(q, 5)
        t1, _, _, c, roll = self._angles(batch)
        radial = np.stack([np.sin(t1), np.zeros_like(t1), np.cos(t1)], axis=1)
        up = np.array([0.0, 1.0, 0.0])
        grip = np.sin(c)[:, None] * radial + np.cos(c)[:, None] * up
        normal = np.cos(c)[:, None] * radial - np.sin(c)[:, None] * up
        side = np.cross(grip, normal)
        x_axis = np.cos(roll)[:, None] * normal + np.sin(roll)[:, None] * side
        out = np.zeros((len(batch), 4, 4))
        out[:, :3, 0], out[:, :3, 1], out[:, :3, 2] = x_axis, np.cross(grip, x_axis), grip
        out[:, :3, 3] = self.tool_points(batch)
        out[:, 3, 3] = 1.0
        return out

    # --- Jacobians ----------------------------------------------------------------------------
    def _columns(self, q: NDArray[np.float64]):
        """d Q / d (theta1, a, b, c) and d Q / d (L1, L2, L3), each a list of (N, 3)."""
        t1, a, b, c, _ = self._angles(q)
        l1, l2, l3 = self.values[:3]
        s1, c1 = np.sin(t1), np.cos(t1)

        def in_plane(d_rho, d_height):
            return np.stack([d_rho * s1, d_height, d_rho * c1], axis=1)

        rho = l1 * np.sin(a) + l2 * np.sin(b) + l3 * np.sin(c)
        d_t1 = np.stack([rho * c1, np.zeros_like(t1), -rho * s1], axis=1)
        # Turning a link turns every link after it.
        d_a = in_plane(*_link_sums([(l1, a), (l2, b), (l3, c)]))
        d_b = in_plane(*_link_sums([(l2, b), (l3, c)]))
        d_c = in_plane(*_link_sums([(l3, c)]))
        lengths = [in_plane(np.sin(x), np.cos(x)) for x in (a, b, c)]
        return [d_t1, d_a, -d_b, d_c, np.zeros_like(d_t1)], lengths

    def tool_jacobian_joints(self, q: ArrayLike) -> NDArray[np.float64]:
        """d Q / d q, (N, 3, 5) metres per rad, analytic (the roll column is zero)."""
        joints, _ = self._columns(as_joint_batch(q, 5))
        return np.stack(joints, axis=2)

    def tool_jacobian_parameters(self, q: ArrayLike) -> NDArray[np.float64]:
        """d Q / d parameters, (N, 3, 8), analytic (offsets act like their joints)."""
        joints, lengths = self._columns(as_joint_batch(q, 5))
        return np.stack(lengths + joints, axis=2)

    # --- inverse kinematics (seed 002 Eq. 4-10) ----------------------------------------------
    def inverse_kinematics(
        self, points_b: ArrayLike, q0: ArrayLike | None = None, *, grip_angle: float = 0.0
    ) -> IKResult:
        """Readings q (N, 5) rad putting the grip centre at points_b (N, 3) m, Eq. 4-10.

        grip_angle: theta6, the grip's angle above the horizontal (rad; the seed grips
        horizontally). The wrist roll is kept from q0 (N, 5) when given, else 0. A target
        fails with the reach or the joint outside its limits named.
        """
        targets = as_point_batch(points_b, "points_b")
        l1, l2, l3 = self.values[:3]
        x1, y1, z1 = targets.T
        t1 = np.arctan2(x1, z1)  # Eq. 7
        y2 = y1 - l3 * np.sin(grip_angle)  # Eq. 4-6: the wrist pitch centre
        x2 = x1 - l3 * np.cos(grip_angle) * np.sin(t1)
        z2 = z1 - l3 * np.cos(grip_angle) * np.cos(t1)
        dist = np.sqrt(x2 * x2 + y2 * y2 + z2 * z2)
        cos_inner = (l1 * l1 + l2 * l2 - dist * dist) / (2 * l1 * l2)
        in_reach = np.abs(cos_inner) <= 1.0
        t3 = np.pi - np.arccos(np.clip(cos_inner, -1.0, 1.0))  # Eq. 8
        safe = np.maximum(dist, 1e-12)
        t2 = np.arccos(np.clip(y2 / safe, -1, 1)) - np.arcsin(
            np.clip(l2 * np.sin(t3) / safe, -1, 1)
        )  # Eq. 9
        t4 = 0.5 * np.pi - grip_angle - t2 - t3  # Eq. 10
        roll = np.zeros_like(t1) if q0 is None else as_joint_batch(q0, 5, "q0")[:, 4]
        off = self.values[3:]
        q = np.stack([t1 - off[0], t2 - off[1], -t3 - off[2], t4 - off[3], roll], axis=1)
        q[:, 0] = np.mod(q[:, 0] + np.pi, 2 * np.pi) - np.pi
        reasons = [
            limit_violation(row, self.joint_names, self.lower, self.upper)
            if ok
            else self._reach_reason(target, d, grip_angle)
            for row, ok, target, d in zip(q, in_reach, targets, dist, strict=True)
        ]
        success = np.array([r is None for r in reasons])
        q = np.where(success[:, None], q, np.clip(q, self.lower, self.upper))
        residual = np.linalg.norm(self.tool_points(q) - targets, axis=1)
        return IKResult(q, success, residual, tuple(reasons))

    def _reach_reason(self, target: NDArray[np.float64], wrist: float, grip_angle: float) -> str:
        l1, l2 = self.values[:2]
        distance = float(np.linalg.norm(target))
        if distance > self.reach:
            return (
                f"point is {1e3 * distance:.0f} mm from the shoulder, beyond the "
                f"{1e3 * self.reach:.0f} mm reach"
            )
        if wrist > l1 + l2:
            limit = f"beyond the {1e3 * (l1 + l2):.0f} mm the upper arm and forearm reach"
        else:
            limit = f"closer than the {1e3 * abs(l1 - l2):.0f} mm the upper arm and forearm fold to"
        return (
            f"with the grip at {np.degrees(grip_angle):.0f} deg to the horizontal the wrist "
            f"would be {1e3 * wrist:.0f} mm from the shoulder, {limit}"
        )

    def reachability(
        self, points_b: ArrayLike, *, grip_angle: float = 0.0
    ) -> tuple[NDArray[np.bool_], tuple[str | None, ...]]:
        """Whether each grip centre (N, 3) m is reachable with the grip at grip_angle (rad)."""
        result = self.inverse_kinematics(points_b, grip_angle=grip_angle)
        return result.success, result.reasons


def _link_sums(links) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(sum L cos x, -sum L sin x): the in-plane velocity when links [(L, x)] turn together."""
    d_rho = sum(length * np.cos(x) for length, x in links)
    d_height = -sum(length * np.sin(x) for length, x in links)
    return d_rho, d_height
