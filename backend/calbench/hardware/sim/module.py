"""A simulated harvester module: arm, stereo rig, measurement rig, faults and the ground truth.

`SimModule` ties together a `SimArm` (true geometry, relative encoders), a `SimStereoRig` (true
cameras on their mount), the constraint plate of seed 000 §4 or the sphere fixture of seed 001,
and a `SimFaults`. `truth()` returns the ground truth in the terms of the published calibration
document (FORMATS.md: stereo, T_w_r, robot, T_b_w) plus the encoder offsets; `robot` is the
model that maps the *current* encoder readings to the true tool point, so it changes at every
`power_cycle()`. `kinematic_samples` collects a kinematic data set the way the seeds do:
marker dots on the plate measured under the magnifier (seed 000 §4.3, `marking.py`), or the
sphere fixture in the hand seen by the stereo rig on the neck (seed 001, `sphere_fixture.py`).
The rig sees the plate's tool unless `show` gives it a fruit scene (`fruit_scene.py`). This
module holds the assembly (the mount, what the rig sees, the truth); the methods that measure
delegate to those modules.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, from_rotvec_t, invert
from calbench.hardware.sim import fruit_scene as _fruit
from calbench.hardware.sim import marking as _marking
from calbench.hardware.sim import sphere_fixture as _sphere
from calbench.hardware.sim import sphere_render as _sphere_render
from calbench.hardware.sim.arm import SimArm
from calbench.hardware.sim.faults import SimFaults
from calbench.hardware.sim.fruit import FruitScene, render_scene
from calbench.hardware.sim.plate import ConstraintPlate
from calbench.hardware.sim.rig import RenderSettings, SimStereoRig
from calbench.hardware.sim.spec import KinematicSamples, ModuleSpec, SimTruth
from calbench.vision.camera import CameraModel


class SimModule:
    """One simulated module built from a ModuleSpec; arm and rig are its Robot and StereoCamera."""

    def __init__(
        self,
        spec: ModuleSpec,
        rng: np.random.Generator,
        *,
        speed_factor: float = 1.0,
        render: RenderSettings | None = None,
        offset_std: float = np.deg2rad(1.0),
    ) -> None:
        self.spec = spec
        self.module_id = spec.module_id
        self.faults = SimFaults()
        self.arm = SimArm(
            spec.true_geometry,
            name=f"{spec.module_id}/arm",
            home_q=spec.home_q,
            rng=rng,
            faults=self.faults,
            speed_factor=speed_factor,
            offset_std=offset_std,
        )
        self.neck: SimArm | None = None
        if spec.neck is not None:
            self.neck = SimArm(
                spec.neck.true_geometry,
                name=f"{spec.module_id}/neck",
                home_q=spec.neck.home_q,
                rng=rng,
                faults=self.faults,
                speed_factor=speed_factor,
                offset_std=offset_std,
            )
        self.plate = ConstraintPlate(h_ref=spec.h_ref, T_w_ref=spec.T_w_ref)
        self.rig = SimStereoRig(
            spec.rig, name=f"{spec.module_id}/stereo", mount=self._mount(), rng=rng,
            faults=self.faults, render=render,
        )
        self.rig.scene = self.plate_scene

    def _mount(self) -> Callable[[], NDArray[np.float64]]:
        spec = self.spec
        T_w_b = invert(spec.T_b_w)
        if spec.mount == "fixed":
            return lambda: spec.T_w_r0
        if spec.mount == "waist":
            axis = np.asarray(spec.waist_axis, dtype=np.float64)
            waist = int(spec.true_geometry.offset_parameter_indices[0])
            zero = float(spec.true_geometry.parameters[waist])

            def on_waist() -> NDArray[np.float64]:
                turn = from_rotvec_t(axis * (self.arm.q_physical[0] + zero), np.zeros(3))
                return compose(T_w_b, turn, spec.T_b_r0)

            return on_waist
        if spec.mount == "neck" and self.neck is not None:
            T_e_r = spec.neck.T_e_r
            return lambda: compose(T_w_b, self.T_b_e(), T_e_r)
        raise InvalidInputError(f"unknown camera mount '{spec.mount}' for {spec.module_id}")

    def T_b_e(self) -> NDArray[np.float64]:
        """The true eye frame of the neck (4, 4) in the base frame now (a module with a neck)."""
        assert self.neck is not None
        return self.neck.true_geometry.link_transforms(self.neck.q_physical[None, :])[0]

    def plate_scene(
        self, camera: CameraModel, T_c_w: NDArray[np.float64], rng: np.random.Generator
    ) -> NDArray[np.uint8]:
        """The current view of the plate's tool (the rig's default scene)."""
        return self.rig.target_image(camera, self.plate.target, compose(T_c_w, self.plate.T_w_g()))

    def show(self, scene: FruitScene | None) -> None:
        """Make the rig see `scene` from now on (None: the plate's tool again)."""
        if scene is None:
            self.rig.scene = self.plate_scene
            return
        noise = self.rig.render.noise_std
        self.rig.scene = lambda camera, T_c_w, rng: render_scene(
            scene, camera, T_c_w, rng, noise_std=noise
        )

    def truth(self) -> SimTruth:
        """The ground truth now (see the module docstring)."""
        neck = self.neck
        return SimTruth(
            module_id=self.module_id,
            stereo=self.spec.rig,
            T_w_r=self.rig.T_w_r(),
            robot=self.arm.readings_model(),
            T_b_w=self.spec.T_b_w.copy(),
            encoder_offsets=self.arm.encoder_offsets.copy(),
            camera_chain=None if neck is None else neck.readings_model(),
            camera_encoder_offsets=None if neck is None else neck.encoder_offsets.copy(),
        )

    def power_cycle(self) -> NDArray[np.float64]:
        """Power the module off and on: new encoder offsets (arm, then neck), returned."""
        offsets = [self.arm.power_cycle()]
        if self.neck is not None:
            offsets.append(self.neck.power_cycle())
        return np.concatenate(offsets)

    def kinematic_samples(self, n: int, rng: np.random.Generator) -> KinematicSamples:
        """Collect about `n` kinematic samples by the module's measurement method."""
        if self.spec.measurement == "sphere":
            return self.observe_sphere(n, rng)
        heights = self.spec.plate_heights
        return self.mark_plate_points(int(np.ceil(n / len(heights))), rng, heights)

    # The measurements live in their own modules; as class attributes their functions (which
    # take the module first) are this class's methods, with their signatures and docstrings.
    mark_plate_points = _marking.mark_plate_points
    mark_dots = _marking.mark_dots
    observe_sphere = _sphere.observe_sphere
    observe_sphere_rendered = _sphere_render.observe_sphere_rendered  # images -> depth -> finder
    sphere_view = _sphere.sphere_view
    fruit_scene = _fruit.fruit_scene
    fruit_view = _fruit.fruit_view
