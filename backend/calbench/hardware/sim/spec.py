"""What a simulated module is made of, and what it reports: specs, truth, samples.

`ModuleSpec` (and `NeckSpec`) fix a module as a preset draws it (presets.py); `SimTruth` is the
ground truth a `SimModule` reports; `KinematicSamples` and `MarkedDots` are what it measures.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from calbench.hardware.sim.plate import SEED_HEIGHTS, MarkMeasurement
from calbench.hardware.sim.rig import StereoRigTruth
from calbench.robot.model import KinematicArm
from calbench.solve.kinematic_model import KinematicDataset


@dataclass(frozen=True)
class NeckSpec:
    """A camera on a chain of its own (Robonaut's neck): nominal and true chains from the arm's
    root to the eye frame (the chain's last link frame), the home readings and
    how many leading joints aim the head (the rest stay where they are); T_e_r (4, 4) is the
    right camera in the eye frame (the eye frame's z is a joint axis, not the optical axis)."""

    nominal: KinematicArm
    true_geometry: KinematicArm
    home_q: NDArray[np.float64]
    T_e_r: NDArray[np.float64]
    n_aiming: int = 2


@dataclass(frozen=True)
class ModuleSpec:
    """Everything a preset fixes about one module (see presets.py).

    mount: "fixed" (T_w_r0 is the rig pose in the world), "waist" (T_b_r0 is the rig in the
    base frame at waist angle 0; the rig turns with joint 0 about `waist_axis`) or "neck".
    measurement: "plate" (marker dots at `plate_heights`) or "sphere" (the fixture seen by the
    rig on the neck). grip_angles: for an arm whose inverse kinematics takes the grip's angle
    (the RV-M1), the angles (rad) the marker is held at in turn, so the wrist pitch varies.
    """

    module_id: str
    preset: str
    nominal: KinematicArm
    true_geometry: KinematicArm
    home_q: NDArray[np.float64]
    rig: StereoRigTruth
    T_b_w: NDArray[np.float64]
    T_b_w_nominal: NDArray[np.float64]
    mount: str = "fixed"
    T_w_r0: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    T_b_r0: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    neck: NeckSpec | None = None
    measurement: str = "plate"
    h_ref: float = 0.8
    plate_heights: tuple[float, ...] = SEED_HEIGHTS
    waist_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    grip_angles: tuple[float, ...] = ()
    T_w_ref: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    sphere_radius: float = 0.035
    sample_fraction: float = 0.6
    sphere_px_std: float = 0.25


@dataclass(frozen=True)
class SimTruth:
    """Ground truth of a module now: the cameras and T_r_l, T_w_r (4, 4), the arm model that
    maps current readings to the tool point (`robot`), T_b_w, the encoder offsets (n,) rad
    (true angle - reading) and, with a neck, the camera chain and its offsets."""

    module_id: str
    stereo: StereoRigTruth
    T_w_r: NDArray[np.float64]
    robot: KinematicArm
    T_b_w: NDArray[np.float64]
    encoder_offsets: NDArray[np.float64]
    camera_chain: KinematicArm | None = None
    camera_encoder_offsets: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class MarkedDots:
    """Dots the marker drew: `indices` (M,) of the requested points reached, the joint
    readings (M, n) rad there, and their measurement on the plate (world frame)."""

    indices: NDArray[np.int64]
    joints: NDArray[np.float64]
    marks: MarkMeasurement


@dataclass(frozen=True)
class KinematicSamples:
    """A kinematic data set with the nominal models (`dataset`) and the true tool points (N, 3)
    in the measurement frame that its measured points estimate."""

    dataset: KinematicDataset
    true_points: NDArray[np.float64]
