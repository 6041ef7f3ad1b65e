"""A simulated harvester module: arm, stereo rig, measurement rig, faults and the ground truth.

`SimModule` ties together a `SimArm` (true geometry, relative encoders), a `SimStereoRig` (true
cameras on their mount), the constraint plate of seed 000 §4 or the sphere fixture of seed 001,
and a `SimFaults`. `truth()` returns the ground truth in the terms of the published calibration
document (FORMATS.md: stereo, T_w_r, robot, T_b_w) plus the encoder offsets; `robot` is the
model that maps the *current* encoder readings to the true tool point, so it changes at every
`power_cycle()`. `kinematic_samples` collects a kinematic data set the way the seeds do:
marker dots on the plate measured under the magnifier (seed 000 §4.3), or the sphere fixture in
the hand seen by the stereo rig on the neck (seed 001).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import compose, from_rotvec_t, invert, transform_points
from calbench.hardware.protocols import StereoFrame
from calbench.hardware.sim.arm import SimArm
from calbench.hardware.sim.faults import SimFaults
from calbench.hardware.sim.fruit import FruitScene, kiwifruit_canopy, red_chilies, render_scene
from calbench.hardware.sim.plate import (
    SEED_HEIGHTS,
    ConstraintPlate,
    MarkMeasurement,
    PlateSetting,
)
from calbench.hardware.sim.rig import RenderSettings, SimStereoRig
from calbench.hardware.sim.spec import KinematicSamples, MarkedDots, ModuleSpec, SimTruth
from calbench.hardware.sim.sphere import DepthMapSettings, sphere_depth_map
from calbench.robot.model import KinematicArm
from calbench.solve.kinematic_model import KinematicDataset
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.targets import DotGrid

_PRESS = 0.004  # marker spring compression aimed at when touching off on the plate, m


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
            return lambda: compose(T_w_b, self._T_b_e(), T_e_r)
        raise InvalidInputError(f"unknown camera mount '{spec.mount}' for {spec.module_id}")

    def plate_scene(
        self, camera: CameraModel, T_c_w: NDArray[np.float64], rng: np.random.Generator
    ) -> NDArray[np.uint8]:
        """The current view of the plate's tool (the rig's default scene)."""
        return self.rig.target_image(camera, self.plate.target, compose(T_c_w, self.plate.T_w_t()))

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

    # --- marker dots on the constraint plate (seed 000 §4.3) ------------------------------------
    def mark_plate_points(
        self, per_height: int, rng: np.random.Generator, heights: tuple[float, ...] = SEED_HEIGHTS
    ) -> KinematicSamples:
        """Drive the marker to `per_height` random dots of the 17x13 grid at each plate height
        with the nominal model, mark and measure them; points are in the world frame. The
        plate gets its tool and setting back afterwards."""
        grid = DotGrid()
        mounted, setting = self.plate.target, self.plate.setting
        runs = []
        for h in heights:
            self.plate.mount(grid, PlateSetting(height=h))
            order = rng.permutation(grid.n_points)
            runs.append(self.mark_dots(grid.object_points()[order, :2], rng, limit=per_height))
        self.arm.home()
        self.plate.mount(mounted, setting)
        runs = [r for r in runs if len(r.joints)]
        if not runs:
            raise DegenerateDataError(
                f"{self.module_id}: the marker reached no dot of the plate at {heights} m"
            )
        joints = np.vstack([r.joints for r in runs])
        dataset = KinematicDataset(
            robot=self.spec.nominal,
            joints=joints,
            points=np.vstack([r.marks.points_w for r in runs]),
            T_measurement_base=invert(self.spec.T_b_w_nominal),
            ids=tuple(f"d{i:03d}" for i in range(len(joints))),
            measurement_frame="world",
        )
        return KinematicSamples(
            dataset=dataset, true_points=np.vstack([r.marks.true_points_w for r in runs])
        )

    def mark_dots(
        self,
        xy_t: NDArray[np.float64],
        rng: np.random.Generator,
        *,
        model: KinematicArm | None = None,
        T_b_w: NDArray[np.float64] | None = None,
        limit: int | None = None,
    ) -> MarkedDots:
        """Drive the marker to the points xy_t (N, 2) m of the plate's tool frame, as the
        controller computes them with `model` and `T_b_w` (default: the nominal ones; pass a
        calibration to verify it, seed 000 §5), pressing until the dial reads about 4 mm;
        mark and measure each dot reached (at most `limit`). Unreachable points are skipped."""
        model = self.spec.nominal if model is None else model
        T_b_w = self.spec.T_b_w_nominal if T_b_w is None else np.asarray(T_b_w, dtype=float)
        T_w_t = self.plate.T_w_t()
        indices, joints, tips = [], [], []
        for i, xy in enumerate(np.asarray(xy_t, dtype=np.float64).reshape(-1, 2)):
            if limit is not None and len(indices) == limit:
                break
            got = self._touch_off(model, compose(T_b_w, T_w_t), xy, rng)
            if got is not None:
                indices.append(i)
                joints.append(got[0])
                tips.append(got[1])
        n = self.arm.n_joints
        marks = (
            self.plate.mark_and_measure(np.array(tips), rng)
            if tips
            else MarkMeasurement(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
        )
        return MarkedDots(np.array(indices, dtype=np.int64), np.array(joints).reshape(-1, n), marks)

    def _touch_off(
        self,
        model: KinematicArm,
        T_b_t: NDArray[np.float64],
        xy: NDArray[np.float64],
        rng: np.random.Generator,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """Joint readings and true tip (world) with the marker pressed on tool point xy, the
        plate's tool believed at T_b_t (base frame)."""
        options = {}
        if self.spec.grip_angles:
            options["grip_angle"] = float(rng.choice(self.spec.grip_angles))
        T_t_b_true = compose(invert(self.plate.T_w_t()), invert(self.spec.T_b_w))
        aim = np.array([xy[0], xy[1], _PRESS])
        comp = 0.0
        for _ in range(4):
            ik = model.inverse_kinematics(
                transform_points(T_b_t, aim[None, :]), self.spec.home_q[None, :], **options
            )
            if not ik.success[0]:
                return None
            self.arm.move_to(ik.q[0])
            comp = float(transform_points(T_t_b_true, self.arm.tool_point_base()[None, :])[0, 2])
            if abs(comp - _PRESS) < 5e-4:
                break
            aim[2] += _PRESS - comp
        if not 0.0 < comp < self.plate.marker.travel:
            return None
        tip_w = transform_points(invert(self.spec.T_b_w), self.arm.tool_point_base()[None, :])[0]
        return self.arm.read_joints(), tip_w

    # --- the sphere fixture seen by the rig on the neck (seed 001) ------------------------------
    def _T_b_e(self) -> NDArray[np.float64]:
        assert self.neck is not None
        return self.neck.true_geometry.link_transforms(self.neck.q_physical[None, :])[0]

    def observe_sphere(self, n: int, rng: np.random.Generator) -> KinematicSamples:
        """Drive the arm to `n` random configurations (within `sample_fraction` of the limits)
        where the rig sees the fixture, aim the head at it and measure its centre in the eye
        frame with the stereo noise of a centre found to `sphere_px_std` px: sigma_x = sigma_y
        = z s / f, sigma_z = z^2 s sqrt(2) / (f B) (seed 002 Eq. 1, differentiated)."""
        if self.neck is None or self.spec.neck is None:
            raise InvalidInputError(f"{self.module_id} has no camera on a neck")
        arm, neck, spec = self.arm, self.neck, self.spec
        mid, half = (arm.lower + arm.upper) / 2, (arm.upper - arm.lower) / 2 * spec.sample_fraction
        rig = spec.rig
        f = rig.right.fx
        baseline = float(np.linalg.norm(rig.T_r_l[:3, 3]))
        s = spec.sphere_px_std
        joints, cams, measured, true = [], [], [], []
        for _ in range(60 * n):
            if len(joints) == n:
                break
            arm.move_to(rng.uniform(mid - half, mid + half))
            p_b = arm.tool_point_base()
            neck.move_to(self._aim_neck(p_b))
            T_e_b = invert(self._T_b_e())
            p_e = transform_points(T_e_b, p_b[None, :])[0]
            p_r = transform_points(invert(spec.neck.T_e_r), p_e[None, :])[0]
            if not self._sphere_visible(p_r):
                continue
            z = p_r[2]
            sigma = np.array([z * s / f, z * s / f, z * z * s * np.sqrt(2) / (f * baseline)])
            noise = rng.normal(0.0, 1.0, 3) * sigma
            measured.append(transform_points(spec.neck.T_e_r, (p_r + noise)[None, :])[0])
            true.append(p_e)
            joints.append(arm.read_joints())
            cams.append(neck.read_joints())
        if len(joints) < n:
            raise DegenerateDataError(
                f"{self.module_id}: the rig saw the sphere fixture in only {len(joints)} of the "
                f"{n} configurations asked for"
            )
        arm.home()
        neck.home()
        dataset = KinematicDataset(
            robot=spec.nominal,
            joints=np.array(joints),
            points=np.array(measured),
            ids=tuple(f"c{i:03d}" for i in range(n)),
            camera_chain=spec.neck.nominal,
            camera_joints=np.array(cams),
            measurement_frame="camera",
        )
        return KinematicSamples(dataset=dataset, true_points=np.array(true))

    def _aim_neck(self, p_b: NDArray[np.float64]) -> NDArray[np.float64]:
        """Neck readings that put the point p_b (base frame) on the right camera's axis, as far
        as the neck limits allow."""
        assert self.neck is not None and self.spec.neck is not None
        neck, T_e_r, k = self.neck, self.spec.neck.T_e_r, self.spec.neck.n_aiming
        q_phys = neck.q_physical
        lo, hi = neck.lower + neck.encoder_offsets, neck.upper + neck.encoder_offsets

        def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
            q = q_phys.copy()
            q[:k] = x
            T_b_r = compose(neck.true_geometry.link_transforms(q[None, :])[0], T_e_r)
            p = transform_points(invert(T_b_r), p_b[None, :])[0]
            return p[:2] / max(np.linalg.norm(p), 1e-9)

        x0 = np.clip(q_phys[:k], lo[:k] + 1e-9, hi[:k] - 1e-9)
        fit = least_squares(residual, x0, bounds=(lo[:k], hi[:k]))
        q = q_phys.copy()
        q[:k] = fit.x
        return np.clip(q - neck.encoder_offsets, neck.lower, neck.upper)

    def _sphere_visible(self, p_r: NDArray[np.float64]) -> bool:
        """Whether the sphere centre p_r (right camera frame) is 0.3-1.5 m ahead and its image
        lies inside both cameras' images."""
        if not 0.3 <= p_r[2] <= 1.5:
            return False
        rig = self.spec.rig
        p_l = transform_points(invert(rig.T_r_l), p_r[None, :])
        for camera, p in ((rig.right, p_r[None, :]), (rig.left, p_l)):
            uv = project_points(camera, p)[0]
            w, h = camera.image_size
            r_px = camera.fx * self.spec.sphere_radius / p[0, 2]
            if not (r_px <= uv[0] <= w - 1 - r_px and r_px <= uv[1] <= h - 1 - r_px):
                return False
        return True

    def sphere_view(
        self, rng: np.random.Generator, settings: DepthMapSettings | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The rig's depth map (H, W) of the sphere fixture now, and the true centre (3,) m in
        the right camera frame."""
        p_w = transform_points(invert(self.spec.T_b_w), self.arm.tool_point_base()[None, :])
        centre_r = transform_points(invert(self.rig.T_w_r()), p_w)[0]
        rig = self.spec.rig
        if settings is None:
            settings = DepthMapSettings(baseline=float(np.linalg.norm(rig.T_r_l[:3, 3])))
        depth = sphere_depth_map(rig.right, centre_r, self.spec.sphere_radius, rng, settings)
        return depth, centre_r

    # --- fruit ------------------------------------------------------------------------------------
    def fruit_scene(self, rng: np.random.Generator) -> FruitScene:
        """A fresh fruit scene for this module: kiwifruit clusters under the canopy above the
        plate (kiwifruit, harvester), red chilies before the rig (rvm1, robonaut)."""
        if self.spec.preset in ("kiwifruit", "harvester"):
            return kiwifruit_canopy(rng, centre_w=self.spec.T_w_ref[:3, 3])
        return red_chilies(rng, T_w_r=self.rig.T_w_r())

    def fruit_view(self, rng: np.random.Generator) -> tuple[StereoFrame, FruitScene]:
        """One stereo capture of a fresh fruit scene and the scene (its `positions_w` are the
        true fruit centres); the rig sees the plate again afterwards."""
        scene = self.fruit_scene(rng)
        self.show(scene)
        try:
            return self.rig.capture(), scene
        finally:
            self.show(None)

    def show(self, scene: FruitScene | None) -> None:
        """Make the rig see `scene` from now on (None: the plate's tool again)."""
        if scene is None:
            self.rig.scene = self.plate_scene
            return
        noise = self.rig.render.noise_std
        self.rig.scene = lambda camera, T_c_w, rng: render_scene(
            scene, camera, T_c_w, rng, noise_std=noise
        )
