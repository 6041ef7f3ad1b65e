"""The simulator's `SphereFixture` (hardware/protocols.py): Robonaut's head watching the sphere
in its hand (seed 001), for the hand-eye sessions.

It draws prerecorded configurations where the head can see the sphere (within the preset's
`sample_fraction` of the arm's limits, as `observe_sphere` does), turns the neck towards the
hand (the head tracks it; the simulator aims with the true geometry, as visual tracking would),
gives the rig's depth map of the sphere (`SimModule.sphere_view`), and plays the operator of
gathering by observation: a scripted wander through the same region of the workspace, one
still pose per step. The workflow reaches it only through the protocol; it also answers the
plate's `Fixture` methods, refusing them, so that it can sit in a module rig's fixture slot.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from calbench.errors import ConflictError, DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import compose, invert, transform_points
from calbench.hardware.protocols import DotReading, SphereView
from calbench.hardware.sim.arm import SimArm
from calbench.hardware.sim.module import SimModule
from calbench.hardware.sim.sphere_fixture import _aim_neck, _sphere_visible
from calbench.vision.targets import Board

_TRIES_PER_CONFIGURATION = 60  # as observe_sphere: most random poses hide the hand


class SimSphereFixture:
    """The SphereFixture of a simulated module with a neck; `seed` fixes the depth noise and
    the operator's path."""

    def __init__(self, module: SimModule, seed: int = 0) -> None:
        if module.neck is None or module.spec.neck is None:
            raise InvalidInputError(f"{module.module_id} has no camera on a neck")
        self.module = module
        self.neck: SimArm = module.neck
        self.radius = float(module.spec.sphere_radius)
        self._seed = seed
        self._rng = np.random.default_rng([seed, 41])

    def _region(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        arm, spec = self.module.arm, self.module.spec
        mid = (arm.lower + arm.upper) / 2
        return mid, (arm.upper - arm.lower) / 2 * spec.sample_fraction

    def visible(self, q_arm: NDArray[np.float64],
                q_neck: NDArray[np.float64] | None = None) -> bool:
        """Whether the head sees the sphere with the arm at readings q_arm (n,) rad and the neck
        at q_neck (m,) rad (None: turned towards the hand); nothing moves."""
        module, arm = self.module, self.module.arm
        p_b = arm.true_geometry.tool_points((np.asarray(q_arm) + arm.encoder_offsets)[None])[0]
        neck = _aim_neck(module, p_b) if q_neck is None else np.asarray(q_neck, np.float64)
        return self._visible_from(neck, p_b)

    def _visible_from(self, q_neck: NDArray[np.float64], p_b: NDArray[np.float64]) -> bool:
        neck, spec = self.neck, self.module.spec
        assert spec.neck is not None
        T_b_e = neck.true_geometry.link_transforms((q_neck + neck.encoder_offsets)[None])[0]
        p_r = transform_points(invert(compose(T_b_e, spec.neck.T_e_r)), p_b[None, :])[0]
        return _sphere_visible(self.module, p_r)

    def configurations(self, n: int, seed: int) -> NDArray[np.float64]:
        """n arm configurations (n, n_arm) rad where the head sees the sphere (module
        docstring); DegenerateDataError when too few of the random poses show it."""
        if n < 1:
            raise InvalidInputError(f"ask for at least one configuration, not {n}")
        rng = np.random.default_rng([self._seed, seed, 43])
        mid, half = self._region()
        out: list[NDArray[np.float64]] = []
        for _ in range(_TRIES_PER_CONFIGURATION * n):
            if len(out) == n:
                break
            q = rng.uniform(mid - half, mid + half)
            if self.visible(q):
                out.append(q)
        if len(out) < n:
            raise DegenerateDataError(
                f"{self.module.module_id}: the head saw the sphere in only {len(out)} of the {n} "
                "configurations asked for"
            )
        return np.array(out)

    def point_head(self) -> None:
        """Turn the neck towards the sphere (the head's tracking)."""
        self.neck.move_to(_aim_neck(self.module, self.module.arm.tool_point_base()))

    def look(self) -> SphereView:
        """Arm and neck readings and the right camera's depth map of the sphere now."""
        self.module.faults.check_frame(self.module.rig.name)
        arm_q, neck_q = self.module.arm.read_joints(), self.neck.read_joints()
        depth, _ = self.module.sphere_view(self._rng)
        return SphereView(arm_joints=arm_q, neck_joints=neck_q, depth=depth, t=time.time())

    def operator_step(self, k: int) -> None:
        """The scripted operator's k-th still pose: a visible configuration drawn from (seed,
        k), reached at the arm's speed, the head turned towards it."""
        rng = np.random.default_rng([self._seed, k, 47])
        mid, half = self._region()
        for _ in range(_TRIES_PER_CONFIGURATION):
            q = rng.uniform(mid - half, mid + half)
            if self.visible(q):
                break
        self.module.arm.move_to(q)
        self.point_head()

    # The plate's Fixture: a head-and-sphere module has no constraint plate.
    def _no_plate(self) -> ConflictError:
        return ConflictError(
            f"module {self.module.module_id} calibrates with the sphere in its hand, not on the "
            "constraint plate: start a handeye-full or handeye-daily session"
        )

    def mount(self, target: str | Board, *, height: float) -> None:
        raise self._no_plate()

    def present_view(self, k: int, n: int) -> None:
        raise self._no_plate()

    def present_board(self, T_c_g: NDArray[np.float64], *, camera: str = "left") -> None:
        raise self._no_plate()

    def mark_dots(self, xy_g: NDArray[np.float64], *, model: object,
                  T_b_w: NDArray[np.float64]) -> list[DotReading | None]:
        raise self._no_plate()
