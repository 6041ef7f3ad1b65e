"""The simulator's lab test (seed 000 §6): single fake kiwifruit hung under the canopy before
a simulated kiwifruit module, apart from each other so each is its own blob, within the rig's
view and the arm's reach, plus, when asked, fruit the rig sees but the arm cannot reach (a
joint would leave its limits). `SimLabFixture` is the module's plate `Fixture` (SimFixture)
that also answers the `FruitFixture` protocol; the workflow reaches it through the protocols.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from calbench.errors import DegenerateDataError
from calbench.geometry.se3 import from_rotvec_t, invert, transform_points
from calbench.hardware.sim.fixture import SimFixture
from calbench.hardware.sim.fruit import KIWIFRUIT_BGR, Fruit, FruitScene
from calbench.hardware.sim.module import SimModule
from calbench.vision.camera import project_points

SPACING_M = 0.10  # centres at least this far apart: two kiwifruit (~65 mm wide) never touch
APART_PX = 3.0
"""... and their images at least this many of a fruit's image radii apart in both cameras: a
fruit nearer the rig must not hide one behind it."""
MARGIN_PX = 30  # a fruit's centre at least this far inside both images
CANOPY_UP_M = 0.12  # the canopy plane above the plate's reference centre (fruit_scene's)


def _in_view(module: SimModule, p_w: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which world points (N, 3) project at least MARGIN_PX inside both images."""
    rig = module.spec.rig
    T_r_w = invert(module.rig.T_w_r())
    ok = np.ones(len(p_w), dtype=bool)
    for camera, T in ((rig.right, T_r_w), (rig.left, invert(rig.T_r_l) @ T_r_w)):
        uv = project_points(camera, p_w, T)
        w, h = camera.image_size
        ok &= (uv[:, 0] > MARGIN_PX) & (uv[:, 0] < w - MARGIN_PX) & (uv[:, 1] > MARGIN_PX) & (
            uv[:, 1] < h - MARGIN_PX)
    return ok


def _apart(module: SimModule, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    """Whether fruit at a and b (3,) m, world, image APART_PX radii apart in both cameras."""
    rig = module.spec.rig
    T_r_w = invert(module.rig.T_w_r())
    for camera, T in ((rig.right, T_r_w), (rig.left, invert(rig.T_r_l) @ T_r_w)):
        uv = project_points(camera, np.array([a, b]), T)
        z = transform_points(T, np.array([a, b]))[:, 2]
        radius_px = camera.fx * 0.035 / float(np.min(z))  # the larger of the two images
        if np.linalg.norm(uv[0] - uv[1]) < APART_PX * radius_px:
            return False
    return True


def lab_positions(module: SimModule, rng: np.random.Generator, n: int,
                  unreachable: int = 0) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Centres (n + unreachable, 3) m in the world and which the true arm reaches: reachable
    ones within 0.3 m of the plate's reference centre, at most 0.05 m below the fruit line,
    unreachable ones farther out, up to 30 mm above the fruit line (a fruit higher would
    touch the canopy and be seen in part), a joint outside its limits; DegenerateDataError
    when the rig's view holds too few."""
    centre = module.spec.T_w_ref[:3, 3]
    arm = module.arm.readings_model()
    draws = 4000
    out: list[NDArray[np.float64]] = []
    reach: list[bool] = []
    for want, spread, dz, wanted_reach in ((n, 0.3, (-0.05, 0.0), True),
                                            (unreachable, 0.5, (-0.3, 0.03), False)):
        got = 0
        p = centre + np.column_stack([rng.uniform(-spread, spread, (draws, 2)),
                                      rng.uniform(*dz, draws)])
        ik = arm.inverse_kinematics(transform_points(module.spec.T_b_w, p))
        limited = np.array([r is not None and "would need" in r for r in ik.reasons])
        ok = _in_view(module, p) & (ik.success if wanted_reach else limited)
        for q in p[ok]:
            if got == want:
                break
            if all(np.linalg.norm(q - o) >= SPACING_M and _apart(module, q, o) for o in out):
                out.append(q)
                reach.append(wanted_reach)
                got += 1
        if got < want:
            raise DegenerateDataError(
                f"{module.module_id}: only {got} of {want} lab-test fruit fit in the rig's view")
    return np.array(out).reshape(-1, 3), np.array(reach, dtype=bool)


def lab_scene(centres_w: NDArray[np.float64], rng: np.random.Generator,
              canopy_z: float) -> FruitScene:
    """Single kiwifruit (the canopy's shapes and colour) at the given centres, hanging."""
    fruit = tuple(
        Fruit(p, from_rotvec_t(rng.normal(0.0, 0.15, 3), np.zeros(3))[:3, :3],
              np.array([0.030, 0.032, 0.035]) * rng.uniform(0.9, 1.1), KIWIFRUIT_BGR)
        for p in centres_w)
    return FruitScene(fruit, from_rotvec_t(np.zeros(3), [*centres_w[:, :2].mean(axis=0),
                                                         canopy_z]), "canopy")


class SimLabFixture(SimFixture):
    """A simulated kiwifruit module's Fixture with the lab test's fruit (module docstring)."""

    def __init__(self, module: SimModule, seed: int = 0) -> None:
        super().__init__(module, seed)
        self._seed = seed
        self._scene: FruitScene | None = None

    def place_fruit(self, n: int, seed: int, *, unreachable: int = 0) -> int:
        """Hang n reachable and `unreachable` unreachable fruit (module docstring)."""
        rng = np.random.default_rng([self._seed, seed, 53])
        centres, _ = lab_positions(self.module, rng, n, unreachable)
        canopy_z = float(self.module.spec.T_w_ref[2, 3] + CANOPY_UP_M)
        self._scene = lab_scene(centres, rng, canopy_z)
        self.module.show(self._scene)
        return len(centres)

    def clear_fruit(self) -> None:
        self._scene = None
        self.module.show(None)

    def fruit_truth(self) -> NDArray[np.float64] | None:
        return None if self._scene is None else self._scene.positions_w

    def gripper_truth(self) -> NDArray[np.float64] | None:
        """The true pick point in the world: T_w_b times the true tool point."""
        p_b = self.module.arm.tool_point_base()
        return transform_points(invert(self.module.spec.T_b_w), p_b[None, :])[0]
