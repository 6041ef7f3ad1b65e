"""The measurement rig of seed 000 §4: a constraint plate above the arm and the stereo rig.

The plate hangs from a subframe through a ball head, at an adjustable height h (700, 800 or
900 mm above the robot base in the seed) and orientation, and holds one calibration tool: the
9x6 checkerboard (80 mm), the 17x13 dot grid (50 mm), the circular verification array, or the
board a module's technicians use instead of the checkerboard (a ChArUco board, a circle grid); the
tool is a calibration target, so its frame is g (DESIGN.md). The world frame is the tool's
frame (centre of the tool, x along its rows, z up into the plate, away from the cameras below)
with the plate at its reference setting (h_ref, level).

The arm's marker sits on a small spring: driven against the plate it leaves a dot and the
spring compresses; the dial gauge (10 um) reads the compression. The technician then measures
each dot's deviation from its grid dot under a 10x magnifier with 100 um divisions. A measured
marker point is therefore (x, y) of the dot in the tool frame, quantised to 0.1 mm after a small
reading noise, and z = the dial compression, mapped to the world frame by the plate's setting.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, from_rotvec_t, invert, transform_points
from calbench.vision.targets import Board, Checkerboard, PlanarTarget

Tool = PlanarTarget | Board
"""What the plate holds: the seed's tools or any board (ChArUco, circle grids)."""

SEED_HEIGHTS = (0.7, 0.8, 0.9)


@dataclass(frozen=True)
class PlateSetting:
    """Where the plate is: height h (m above the base), ball-head tilt as a rotation vector
    (rad), and a shift (m) of the tool on the plate within its own plane."""

    height: float = 0.8
    tilt: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shift: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class MarkerSpec:
    """The marker, dial gauge and magnifier: spring travel (m), dial resolution (m),
    magnifier division (m), reading noise std (m) of the dot centre, plate flatness std (m)."""

    travel: float = 0.010
    dial_resolution: float = 1e-5
    division: float = 1e-4
    reading_std: float = 5e-5
    flatness_std: float = 1e-4


@dataclass(frozen=True)
class MarkMeasurement:
    """Marker dots measured on the plate: `points_w` (N, 3) measured, `true_points_w` (N, 3)
    the true tip positions, `compression` (N,) m as the dial gauge read it."""

    points_w: NDArray[np.float64]
    true_points_w: NDArray[np.float64]
    compression: NDArray[np.float64]


@dataclass
class ConstraintPlate:
    """The plate and its tool; `T_w_ref` is the tool pose at (h_ref, level) in the world frame
    (the identity for a single module; a harvester's modules share one world frame)."""

    target: Tool = field(default_factory=Checkerboard)
    setting: PlateSetting = field(default_factory=PlateSetting)
    h_ref: float = 0.8
    T_w_ref: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    marker: MarkerSpec = field(default_factory=MarkerSpec)

    def mount(self, target: Tool, setting: PlateSetting | None = None) -> None:
        """Put a tool on the plate (and optionally set height and orientation)."""
        if not isinstance(target, PlanarTarget | Board):
            raise InvalidInputError(f"the plate holds a planar target, got {type(target).__name__}")
        self.target = target
        if setting is not None:
            self.setting = setting

    def T_w_g(self, setting: PlateSetting | None = None) -> NDArray[np.float64]:
        """Pose (4, 4) of the tool frame g in the world frame at `setting` (the current one)."""
        s = self.setting if setting is None else setting
        lift = from_rotvec_t(np.zeros(3), [0.0, 0.0, s.height - self.h_ref])
        tilt = from_rotvec_t(np.asarray(s.tilt, dtype=np.float64), np.zeros(3))
        shift = from_rotvec_t(np.zeros(3), [s.shift[0], s.shift[1], 0.0])
        return compose(self.T_w_ref, lift, tilt, shift)

    def mark_and_measure(self, tips_w: ArrayLike, rng: np.random.Generator) -> MarkMeasurement:
        """Press the marker tips (N, 3), world frame, against the plate and measure the dots.

        A tip is the marker's uncompressed tip; it must lie behind the plate surface by 0 to
        `travel` (the spring compresses by that much), else InvalidInputError names the dot.
        """
        tips = np.asarray(tips_w, dtype=np.float64).reshape(-1, 3)
        T_w_g = self.T_w_g()
        tips_g = transform_points(invert(T_w_g), tips)
        comp = tips_g[:, 2]
        bad = np.flatnonzero((comp < 0.0) | (comp > self.marker.travel))
        if bad.size:
            i = int(bad[0])
            raise InvalidInputError(
                f"marker dot {i}: compression {comp[i] * 1e3:.2f} mm is outside the spring "
                f"travel 0..{self.marker.travel * 1e3:.1f} mm (the marker does not touch the "
                "plate, or bottoms out)"
            )
        m = self.marker
        xy = tips_g[:, :2] + rng.normal(0.0, m.reading_std, (len(tips), 2))
        xy = np.round(xy / m.division) * m.division
        z = comp + rng.normal(0.0, m.flatness_std, len(tips))
        z = np.round(z / m.dial_resolution) * m.dial_resolution
        measured = transform_points(T_w_g, np.column_stack([xy, z]))
        return MarkMeasurement(points_w=measured, true_points_w=tips, compression=comp)
