"""The simulated modules of the three seeds, and a harvester of four kiwifruit modules.

Each preset draws, from a seed, a truth that differs from the nominal models the way a built
machine differs from its drawings: link lengths and the tool point off by a few mm, joint
offsets by a few degrees, cameras with their own focal length, principal point, distortion and
a slightly skewed stereo mount. Decisions where the seeds are silent are stated per preset.

- "kiwifruit" (seed 000): the four-bar arm; two Basler ac1920-40uc with 6 mm lenses
  (1920x1200, 5.86 um pixels: f = 1024 px; `camera_scale` 1/3 by default gives 640x400 images
  for speed), 0.15 m baseline, looking up beside the arm at the constraint plate and the canopy;
  world frame = the plate's tool at h = 800 mm; kinematics measured with the marker on the plate.
- "robonaut" (seed 001): the 7-DOF arm of Table 1 (nominal) and Table 2 (truth, plus 1 mm /
  0.2 deg), the neck chains likewise (but the fixed eye row keeps its nominal theta: Table 2
  turns it by -90 deg, a change of the vision frame's convention), a 640x480 stereo head
  (f = 520 px, 0.1 m baseline) on the neck; world frame = the chest (arm base); the sphere
  fixture (35 mm radius) on the tool point, seen by the head.
- "rvm1" (seed 002): the RV-M1 with two Logitech C270 (640x480, f = 780 px) 8 cm apart on the
  waist, turning with joint 1; world frame = the plate's tool at its reference height.
- "harvester": four "kiwifruit" modules m1-m4, 0.6 m apart along x, in one world frame (m1's).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, from_R_t, from_rotvec_t, invert
from calbench.hardware.sim.rig import StereoRigTruth
from calbench.hardware.sim.spec import ModuleSpec, NeckSpec
from calbench.hardware.sim.views import draw_camera
from calbench.robot import presets as arm_presets
from calbench.robot.model import KinematicArm

PRESETS = ("kiwifruit", "robonaut", "rvm1", "harvester")
HARVESTER_SPACING = 0.6


def perturb_arm(
    model: KinematicArm,
    rng: np.random.Generator,
    *,
    length_std: float = 0.003,
    angle_std: float = np.deg2rad(1.5),
) -> KinematicArm:
    """The arm as built: every length (and tool) parameter moved by N(0, length_std) m, every
    joint offset by N(0, angle_std) rad and every twist ("alpha") by a tenth of that."""
    p = np.array(model.parameters, dtype=np.float64)
    offsets = set(int(i) for i in model.offset_parameter_indices)
    for i, name in enumerate(model.parameter_names):
        if i in offsets:
            p[i] += rng.normal(0.0, angle_std)
        elif "alpha" in name:
            p[i] += rng.normal(0.0, angle_std / 10)
        else:
            p[i] += rng.normal(0.0, length_std)
    return model.with_parameters(p)


def small_motion(
    rng: np.random.Generator, angle_std: float, shift_std: float
) -> NDArray[np.float64]:
    """A random rigid motion (4, 4): rotation of N(0, angle_std) rad per axis, shift in m."""
    return from_rotvec_t(rng.normal(0.0, angle_std, 3), rng.normal(0.0, shift_std, 3))


def _translation(x: float, y: float, z: float) -> NDArray[np.float64]:
    return from_rotvec_t(np.zeros(3), [x, y, z])


def stereo_truth(
    rng: np.random.Generator,
    *,
    image_size: tuple[int, int],
    f_px: float,
    dist: tuple[float, ...],
    baseline: float,
) -> StereoRigTruth:
    """Two true cameras and T_r_l: the left camera `baseline` m to the left (-x) of the right
    one, mounted 0.3 deg and 1 mm off parallel."""
    left = draw_camera(rng, image_size=image_size, f_px=f_px, dist=dist)
    right = draw_camera(rng, image_size=image_size, f_px=f_px, dist=dist)
    T_r_l = compose(_translation(-baseline, 0.0, 0.0), small_motion(rng, np.deg2rad(0.3), 0.001))
    return StereoRigTruth(left=left, right=right, T_r_l=T_r_l)


def _scaled(size: tuple[int, int], f_px: float, scale: float) -> tuple[tuple[int, int], float]:
    return (int(round(size[0] * scale)), int(round(size[1] * scale))), f_px * scale


def robonaut(rng: np.random.Generator, module_id: str, camera_scale: float = 1.0) -> ModuleSpec:
    """Robonaut Unit A: right arm and neck with the head's stereo rig (seed 001)."""
    nominal = arm_presets.robonaut_arm_nominal()
    truth = perturb_arm(arm_presets.robonaut_arm_truth(), rng, length_std=0.001,
                        angle_std=np.deg2rad(0.2))
    neck_nominal = arm_presets.robonaut_neck_nominal()
    neck_truth = perturb_arm(_same_eye_frame(arm_presets.robonaut_neck_truth(), neck_nominal),
                             rng, length_std=0.001, angle_std=np.deg2rad(0.2))
    size, f = _scaled((640, 480), 520.0, camera_scale)
    rig = stereo_truth(rng, image_size=size, f_px=f, dist=(-0.12, 0.05, 0.0, 0.0, 0.0),
                       baseline=0.1)
    home = np.zeros(len(nominal.joint_names))
    neck_home = np.zeros(len(neck_nominal.joint_names))
    T_e_r = _eye_camera(neck_truth, neck_home, truth, rng)
    return ModuleSpec(
        module_id=module_id, preset="robonaut", nominal=nominal, true_geometry=truth, home_q=home,
        rig=rig, T_b_w=np.eye(4), T_b_w_nominal=np.eye(4), mount="neck",
        neck=NeckSpec(
            nominal=neck_nominal, true_geometry=neck_truth, home_q=neck_home, T_e_r=T_e_r
        ),
        measurement="sphere",
    )


def _same_eye_frame(truth: KinematicArm, nominal: KinematicArm) -> KinematicArm:
    """Table 2 turns the fixed eye row by -90 deg (its vision frame convention); the simulator
    keeps the nominal eye frame so that the nominal neck predicts within centimetres."""
    p = np.array(truth.parameters)
    last = int(nominal.offset_parameter_indices[-1])
    p[last] = nominal.parameters[last]
    return truth.with_parameters(p)


def _eye_camera(
    neck: KinematicArm, neck_home: NDArray[np.float64], arm: KinematicArm, rng: np.random.Generator
) -> NDArray[np.float64]:
    """T_e_r: the right camera on the head, its optical axis towards the middle of the arm's
    workspace with the neck at home, x horizontal-ish (a built head, 0.5 deg off)."""
    mid = (arm.lower + arm.upper) / 2
    half = (arm.upper - arm.lower) / 2 * 0.6
    tips = arm.tool_points(rng.uniform(mid - half, mid + half, (400, len(mid))))
    T_b_e = neck.link_transforms(neck_home[None, :])[0]
    z = np.median(tips, axis=0) - T_b_e[:3, 3]
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-6 else np.array([1.0, 0.0, 0.0])
    T_b_r = from_R_t(np.column_stack([x, np.cross(z, x), z]), T_b_e[:3, 3])
    return compose(invert(T_b_e), T_b_r, small_motion(rng, np.deg2rad(0.5), 0.0))


def kiwifruit(rng: np.random.Generator, module_id: str, camera_scale: float = 1 / 3) -> ModuleSpec:
    """One kiwifruit module (seed 000): HOME pick point (0, 0.45, 0.75) m in the base frame,
    the plate's tool centred above it at h = 800 mm, world axes along the base's; the rig
    0.65 m below the plate (0.15 m above the base), beside HOME, looking up."""
    nominal = arm_presets.kiwifruit_arm_nominal()
    truth = perturb_arm(nominal, rng)
    size, f = _scaled((1920, 1200), 1024.0, camera_scale)
    rig = stereo_truth(rng, image_size=size, f_px=f, dist=(-0.21, 0.11, 0.0, 0.0, -0.02),
                       baseline=0.15)
    T_b_w_nominal = _translation(0.0, 0.45, 0.8)
    return ModuleSpec(
        module_id=module_id, preset="kiwifruit", nominal=nominal, true_geometry=truth,
        home_q=np.zeros(3), rig=rig,
        T_b_w=compose(T_b_w_nominal, small_motion(rng, np.deg2rad(0.3), 0.003)),
        T_b_w_nominal=T_b_w_nominal,
        T_w_r0=compose(_translation(0.075, 0.05, -0.65), small_motion(rng, np.deg2rad(1.0), 0.002)),
    )


def rvm1(rng: np.random.Generator, module_id: str, camera_scale: float = 1.0) -> ModuleSpec:
    """The RV-M1 (seed 002): base frame at the shoulder, y up, z forward; the two C270 on the
    waist 0.1 m to the left (+x) of the shoulder, looking left (they face the plant after the
    seed's 90 deg turn of the waist); the plate stands upright before the arm, its tool frame
    (the world) 0.42 m ahead with z forward, y down, and is set 0.38 / 0.42 / 0.46 m ahead;
    the marker is held at -30..30 deg to the horizontal so that the wrist pitch varies."""
    nominal = arm_presets.rvm1_nominal()
    truth = perturb_arm(nominal, rng, length_std=0.002)
    size, f = _scaled((640, 480), 780.0, camera_scale)
    rig = stereo_truth(rng, image_size=size, f_px=f, dist=(0.08, -0.3, 0.0, 0.0, 0.0),
                       baseline=0.08)
    T_b_w_nominal = from_R_t(np.diag([-1.0, -1.0, 1.0]), [0.0, 0.0, 0.42])
    R_b_r = np.column_stack([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    T_b_r0 = from_R_t(R_b_r, [0.1, 0.05, 0.0])
    return ModuleSpec(
        module_id=module_id, preset="rvm1", nominal=nominal, true_geometry=truth,
        home_q=np.zeros(5), rig=rig,
        T_b_w=compose(T_b_w_nominal, small_motion(rng, np.deg2rad(0.3), 0.002)),
        T_b_w_nominal=T_b_w_nominal, mount="waist", waist_axis=(0.0, 1.0, 0.0),
        T_b_r0=compose(T_b_r0, small_motion(rng, np.deg2rad(0.5), 0.002)),
        h_ref=0.42, plate_heights=(0.38, 0.42, 0.46),
        grip_angles=tuple(np.deg2rad([-30.0, -15.0, 0.0, 15.0, 30.0])),
    )


DEFAULT_SCALE = {"kiwifruit": 1 / 3, "robonaut": 1.0, "rvm1": 1.0}
Builder = Callable[[np.random.Generator, str, float], ModuleSpec]
BUILDERS: dict[str, Builder] = {"kiwifruit": kiwifruit, "robonaut": robonaut, "rvm1": rvm1}


def module_specs(preset: str, seed: int, camera_scale: float | None = None) -> list[ModuleSpec]:
    """The modules of `preset` drawn from `seed` (one, or four for "harvester")."""
    if preset not in PRESETS:
        raise InvalidInputError(f"unknown simulator preset '{preset}'; choose one of {PRESETS}")
    rng = np.random.default_rng(seed)
    if preset == "harvester":
        scale = camera_scale or DEFAULT_SCALE["kiwifruit"]
        return [_shifted(kiwifruit(rng, f"m{k + 1}", scale), k) for k in range(4)]
    return [BUILDERS[preset](rng, "m1", camera_scale or DEFAULT_SCALE[preset])]


def _shifted(spec: ModuleSpec, k: int) -> ModuleSpec:
    """Module k of a harvester: its base, rig and plate moved k * spacing along world x.

    `spec` is drawn in the module's own world frame s (a lone module's w); T_w_s places s in
    the harvester's world w, so each transform to or from s is re-expressed in w."""
    T_w_s = _translation(k * HARVESTER_SPACING, 0.0, 0.0)
    return replace(
        spec,
        preset="harvester",
        T_b_w=compose(spec.T_b_w, invert(T_w_s)),
        T_b_w_nominal=compose(spec.T_b_w_nominal, invert(T_w_s)),
        T_w_r0=compose(T_w_s, spec.T_w_r0),
        T_w_ref=compose(T_w_s, spec.T_w_ref),
    )

