"""The kiwifruit harvesting arm of seed 000 (Eq. 18): three links driven from the base.

Motor 1 turns the arm about the vertical axis (theta1), motor 2 tilts link 2 from the vertical
(theta2), and motor 3 drives link 3 through a four-bar linkage (crank a2 at the shoulder,
coupler b2, rocker c2 at the elbow); a second four-bar (a3, b3, c3) sets the gripper angle.
With theta_i = q_i + theta{i}_offset (q: the joint readings, rad):

    e2^2     = a2^2 + l2^2 - 2 a2 l2 cos(theta2 - theta3)
    phi      = asin(a2 sin(theta2 - theta3) / e2) + acos((e2^2 + c2^2 - b2^2) / (2 e2 c2))
    theta3'  = pi/2 - theta2 - phi                      (link 3 above the horizontal)
    e3^2     = a3^2 + l3^2 - 2 a3 l3 cos(phi)
    varphi   = asin(a3 sin(phi) / e3) + acos((e3^2 + c3^2 - b3^2) / (2 e3 c3))
    theta4   = pi - (varphi - theta3')                  (gripper angle, pi/2 = vertical)
    r        = l2 sin(theta2) + l3 cos(theta3') + g2
    Q_b      = (r sin(theta1) + g1 cos(theta1),  r cos(theta1) - g1 sin(theta1),
                l1 + l2 cos(theta2) + l3 sin(theta3') + g3)

The seed prints "+ g1 sin(theta1)" in the y row; that is not a rotation about the vertical
axis (the lateral offset g1 would not turn with the arm), so the sign is taken as "-" here.

Parameters (FORMATS.md "parameters" of type "kiwifruit-fourbar"), metres and rad:
l1 (base height), l2, l3 (links 2 and 3), a2, b2, c2 and a3, b3, c3 (the two four-bars),
g1, g2, g3 (the seed's geometric variations: lateral, radial and vertical offsets of the pick
point), theta1_offset, theta2_offset, theta3_offset (encoder zeros; the 'offsets' variant).
a3, b3, c3 only turn the gripper: the pick point does not depend on them.

Inverse kinematics (position of the pick point, the seed's vertical-gripper assumption: the
gripper stays upright so the pick point is the end of link 3 plus the constant offsets g):
theta1 from the horizontal direction, theta2 and theta3' from the planar two-link triangle
(elbow above the line shoulder-target, as at HOME), theta3 by solving the four-bar for phi.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.robot.model import IKResult, as_joint_batch, as_point_batch, limit_violation
from calbench.robot.named import NamedParameterArm

PARAMETER_NAMES = (
    "l1", "l2", "l3", "a2", "b2", "c2", "a3", "b3", "c3", "g1", "g2", "g3",
    "theta1_offset", "theta2_offset", "theta3_offset",
)  # fmt: skip
_IDX = {name: i for i, name in enumerate(PARAMETER_NAMES)}


@dataclass(frozen=True)
class _Linkage:
    """The four-bar angle phi and its partial derivatives (each (N,))."""

    phi: NDArray[np.float64]
    d_delta: NDArray[np.float64]
    d_a: NDArray[np.float64]
    d_b: NDArray[np.float64]
    d_c: NDArray[np.float64]
    d_l: NDArray[np.float64]


def four_bar_angle(
    delta: NDArray[np.float64], a: float, b: float, c: float, link: float
) -> _Linkage:
    """phi = asin(a sin(delta) / e) + acos((e^2 + c^2 - b^2) / (2 e c)) with
    e^2 = a^2 + link^2 - 2 a link cos(delta) (seed 000, under Eq. 18), and its partials."""
    cd, sd = np.cos(delta), np.sin(delta)
    e = np.sqrt(a * a + link * link - 2 * a * link * cd)
    e_delta, e_a, e_l = a * link * sd / e, (a - link * cd) / e, (link - a * cd) / e
    s = a * sd / e
    ds = 1.0 / np.sqrt(1.0 - s * s)
    k = (e * e + c * c - b * b) / (2 * e * c)
    dk = -1.0 / np.sqrt(1.0 - k * k)
    k_e = 1.0 / (2 * c) - (c * c - b * b) / (2 * e * e * c)
    s_e = -s / e
    return _Linkage(
        phi=np.arcsin(s) + np.arccos(k),
        d_delta=ds * (a * cd / e + s_e * e_delta) + dk * k_e * e_delta,
        d_a=ds * (sd / e + s_e * e_a) + dk * k_e * e_a,
        d_b=dk * (-b / (e * c)),
        d_c=dk * (1.0 / (2 * e) + b * b / (2 * e * c * c) - e / (2 * c * c)),
        d_l=ds * s_e * e_l + dk * k_e * e_l,
    )


@dataclass(frozen=True, eq=False)
class KiwifruitArm(NamedParameterArm):
    """The 3-DOF kiwifruit arm of seed 000 Eq. 18 (module docstring); implements KinematicArm.

    values: (15,) parameters in the order of PARAMETER_NAMES (m, rad); lower, upper: (3,)
    joint limits of the readings q, rad.
    """

    PARAMETER_NAMES: ClassVar[tuple[str, ...]] = PARAMETER_NAMES
    N_JOINTS: ClassVar[int] = 3
    KIND: ClassVar[str] = "kiwifruit arm"

    joint_names: tuple[str, ...] = ("theta1", "theta2", "theta3")
    _p: dict[str, float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "_p", self.parameter_dict)

    @property
    def offset_parameter_indices(self) -> NDArray[np.int64]:
        return np.array([_IDX[f"theta{i}_offset"] for i in (1, 2, 3)], dtype=np.int64)

    # --- forward model ------------------------------------------------------------------------
    def _angles(self, q: NDArray[np.float64], check: bool = True):
        """theta1, theta2, theta3' (N,) and the first four-bar; InvalidInputError naming the
        first configuration where the linkage cannot close (when check)."""
        p = self._p
        t1 = q[:, 0] + p["theta1_offset"]
        t2 = q[:, 1] + p["theta2_offset"]
        t3 = q[:, 2] + p["theta3_offset"]
        with np.errstate(invalid="ignore", divide="ignore"):
            link = four_bar_angle(t2 - t3, p["a2"], p["b2"], p["c2"], p["l2"])
        bad = np.flatnonzero(~np.isfinite(link.phi))
        if check and bad.size:
            i = int(bad[0])
            raise InvalidInputError(
                f"configuration {i}: the four-bar linkage of '{self.name}' cannot close at "
                f"theta2 - theta3 = {np.degrees(t2[i] - t3[i]):.1f} deg"
            )
        t3p = 0.5 * np.pi - t2 - link.phi
        return t1, t2, t3p, link

    def gripper_angles(self, q: ArrayLike) -> NDArray[np.float64]:
        """theta4 (N,) rad, the gripper's angle above the horizontal (pi/2 = upright)."""
        p = self._p
        _, _, t3p, link = self._angles(as_joint_batch(q, 3))
        varphi = four_bar_angle(link.phi, p["a3"], p["b3"], p["c3"], p["l3"]).phi
        return np.pi - (varphi - t3p)

    def tool_points(self, q: ArrayLike) -> NDArray[np.float64]:
        """Pick point Q_b (N, 3) metres in the base frame for readings q (N, 3) rad (Eq. 18)."""
        t1, t2, t3p, _ = self._angles(as_joint_batch(q, 3))
        return self._point(t1, t2, t3p)

    def _point(self, t1, t2, t3p) -> NDArray[np.float64]:
        p = self._p
        r = p["l2"] * np.sin(t2) + p["l3"] * np.cos(t3p) + p["g2"]
        s1, c1 = np.sin(t1), np.cos(t1)
        z = p["l1"] + p["l2"] * np.cos(t2) + p["l3"] * np.sin(t3p) + p["g3"]
        return np.stack([r * s1 + p["g1"] * c1, r * c1 - p["g1"] * s1, z], axis=1)

    def link_transforms(self, q: ArrayLike) -> NDArray[np.float64]:
        """Gripper frame T_b_n (N, 4, 4): origin at the pick point, z along the gripper, x
        horizontal across the arm's plane."""
        batch = as_joint_batch(q, 3)
        t1 = batch[:, 0] + self._p["theta1_offset"]
        t4 = self.gripper_angles(batch)
        radial = np.stack([np.sin(t1), np.cos(t1), np.zeros_like(t1)], axis=1)
        x_axis = np.stack([np.cos(t1), -np.sin(t1), np.zeros_like(t1)], axis=1)
        z_axis = np.cos(t4)[:, None] * radial
        z_axis[:, 2] = np.sin(t4)
        out = np.zeros((len(batch), 4, 4))
        out[:, :3, 0], out[:, :3, 2] = x_axis, z_axis
        out[:, :3, 1] = np.cross(z_axis, x_axis)
        out[:, :3, 3] = self.tool_points(batch)
        out[:, 3, 3] = 1.0
        return out

    # --- Jacobians ----------------------------------------------------------------------------
    def _jacobians(self, q: NDArray[np.float64]):
        """(d Q / d theta1, d Q / d theta2, d Q / d theta3, d Q / d parameters), analytic."""
        p = self._p
        t1, t2, t3p, link = self._angles(q)
        s1, c1 = np.sin(t1), np.cos(t1)
        r = p["l2"] * np.sin(t2) + p["l3"] * np.cos(t3p) + p["g2"]
        zeros = np.zeros_like(t1)
        horiz = np.stack([s1, c1, zeros], axis=1)  # d Q / d r
        up = np.stack([zeros, zeros, np.ones_like(t1)], axis=1)
        d_t3p = (-p["l3"] * np.sin(t3p))[:, None] * horiz + (p["l3"] * np.cos(t3p))[:, None] * up
        d_t1 = np.stack([r * c1 - p["g1"] * s1, -r * s1 - p["g1"] * c1, zeros], axis=1)
        d_t2_direct = (p["l2"] * np.cos(t2))[:, None] * horiz - (p["l2"] * np.sin(t2))[:, None] * up
        # theta3' = pi/2 - theta2 - phi(theta2 - theta3): both motors move link 3.
        d_t2 = d_t2_direct - d_t3p * (1.0 + link.d_delta)[:, None]
        d_t3 = d_t3p * link.d_delta[:, None]
        jp = np.zeros((len(q), 3, len(PARAMETER_NAMES)))
        jp[:, :, _IDX["l1"]] = up
        jp[:, :, _IDX["l2"]] = (
            np.sin(t2)[:, None] * horiz + np.cos(t2)[:, None] * up - d_t3p * link.d_l[:, None]
        )
        jp[:, :, _IDX["l3"]] = np.cos(t3p)[:, None] * horiz + np.sin(t3p)[:, None] * up
        for name, d_phi in (("a2", link.d_a), ("b2", link.d_b), ("c2", link.d_c)):
            jp[:, :, _IDX[name]] = -d_t3p * d_phi[:, None]
        jp[:, :, _IDX["g1"]] = np.stack([c1, -s1, zeros], axis=1)
        jp[:, :, _IDX["g2"]] = horiz
        jp[:, :, _IDX["g3"]] = up
        jp[:, :, _IDX["theta1_offset"]] = d_t1
        jp[:, :, _IDX["theta2_offset"]] = d_t2
        jp[:, :, _IDX["theta3_offset"]] = d_t3
        return d_t1, d_t2, d_t3, jp

    def tool_jacobian_parameters(self, q: ArrayLike) -> NDArray[np.float64]:
        """d Q_b / d parameters, (N, 3, 15), analytic (a3, b3, c3 columns are zero)."""
        return self._jacobians(as_joint_batch(q, 3))[3]

    def tool_jacobian_joints(self, q: ArrayLike) -> NDArray[np.float64]:
        """d Q_b / d q, (N, 3, 3) metres per rad, analytic."""
        d_t1, d_t2, d_t3, _ = self._jacobians(as_joint_batch(q, 3))
        return np.stack([d_t1, d_t2, d_t3], axis=2)

    # --- inverse kinematics -------------------------------------------------------------------
    def inverse_kinematics(self, points_b: ArrayLike, q0: ArrayLike | None = None) -> IKResult:
        """Readings q (N, 3) rad that put the pick point at points_b (N, 3) m (module docstring).

        Closed form for theta1, theta2 and theta3'; theta3 by bisection of the monotonic
        four-bar relation over the motor's range. q0 is ignored (the solution is unique on
        the HOME branch). Fails with a reason naming the reach or the joint out of its limits.
        """
        targets = as_point_batch(points_b, "points_b")
        p = self._p
        x, y, z = targets.T
        rr = x * x + y * y - p["g1"] ** 2
        r = np.sqrt(np.maximum(rr, 0.0))
        t1 = np.arctan2(x, y) - np.arctan2(p["g1"], r)
        u, w = r - p["g2"], z - p["l1"] - p["g3"]
        l2, l3 = p["l2"], p["l3"]
        cos_bend = (u * u + w * w - l2 * l2 - l3 * l3) / (2 * l2 * l3)
        in_reach = (rr >= 0) & (np.abs(cos_bend) <= 1.0)
        bend = -np.arccos(np.clip(cos_bend, -1.0, 1.0))
        psi2 = np.arctan2(w, u) - np.arctan2(l3 * np.sin(bend), l2 + l3 * np.cos(bend))
        t2, t3p = 0.5 * np.pi - psi2, psi2 + bend
        t1 = np.mod(t1 + np.pi, 2 * np.pi) - np.pi
        q1, q2 = t1 - p["theta1_offset"], t2 - p["theta2_offset"]
        q3 = self._solve_motor3(t2, 0.5 * np.pi - t2 - t3p)
        q = np.stack([q1, q2, q3], axis=1)
        reached = self._point(*self._angles(np.clip(q, self.lower, self.upper), check=False)[:3])
        residual = np.nan_to_num(np.linalg.norm(reached - targets, axis=1), nan=np.inf)
        reasons: list[str | None] = []
        for i in range(len(targets)):
            if not in_reach[i]:
                dist = np.hypot(u[i], w[i])
                reasons.append(
                    f"point is {1e3 * dist:.0f} mm from the shoulder, outside the "
                    f"{1e3 * abs(l2 - l3):.0f}-{1e3 * (l2 + l3):.0f} mm reach of links 2 and 3"
                )
            else:
                reasons.append(limit_violation(q[i], self.joint_names, self.lower, self.upper))
        success = np.array([reason is None for reason in reasons]) & (residual < 1e-6)
        q = np.where(success[:, None], q, np.clip(q, self.lower, self.upper))
        return IKResult(q, success, residual, tuple(reasons))

    def _solve_motor3(
        self, t2: NDArray[np.float64], phi: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Reading q3 (N,) with four_bar_angle(theta2 - theta3) = phi, by bisection over the
        assembled range 0 < theta2 - theta3 < pi, where phi rises with theta3."""
        p = self._p
        lo, hi = t2 - np.pi + 1e-9, t2 - 1e-9
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            with np.errstate(invalid="ignore"):
                got = four_bar_angle(t2 - mid, p["a2"], p["b2"], p["c2"], p["l2"]).phi
            low = got < phi
            lo, hi = np.where(low, mid, lo), np.where(low, hi, mid)
        return 0.5 * (lo + hi) - p["theta3_offset"]

    def reachability(self, points_b: ArrayLike) -> tuple[NDArray[np.bool_], tuple[str | None, ...]]:
        """Whether each pick point (N, 3) m is reachable, with the reason if not."""
        result = self.inverse_kinematics(points_b)
        return result.success, result.reasons
