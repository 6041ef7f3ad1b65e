"""Verification on the circular dot array: polar error tables and accuracy.

Seed 000 §5: a plate with dots on circles about the robot's home axis is set at heights of
700, 800 and 900 mm; each dot is measured (by the stereo rig, by the arm's kinematic model at
the joints that reach it, or marked by the arm driven through the whole hand-eye chain) and
compared with its nominal position. Errors are measured minus nominal, in polar coordinates
about the home axis: r (mm), theta (deg) and z (mm), summarised as in Tables 3-5:

- mean: the signed mean;
- max: the signed value of largest magnitude (Table 3 writes -3.15 for a row whose errors run
  from -3.15 to +2.50);
- range: max - min.

(Table 4's uncalibrated theta row, mean 3.54 with max -5.5 and range 7.78, fits no single
convention; the other eight rows fit this one.) Theta is undefined at the centre dot, which is
left out of the theta statistics. Seed 002 Eq. 11-12 add the Euclidean error Er = |measured -
nominal|, the accuracy percentage 100 (1 - mean(Er / Eu)) with Eu the distance of the nominal
point from the measuring frame's origin; their stability percentage of repeated
measurements (§3.4) is `solve.repeatability`'s. The documents of these results are
`io.verification_format`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import check_transform, transform_points
from calbench.robot.model import ArmModel, IKResult, KinematicArm, as_joint_batch, as_point_batch
from calbench.vision.targets import CircularDotArray

SEED_HEIGHTS = (0.7, 0.8, 0.9)
_PURPLE = np.array([0.267, 0.005, 0.329])
_YELLOW = np.array([0.993, 0.906, 0.144])


@dataclass(frozen=True)
class ErrorSummary:
    """Signed mean, signed value of largest magnitude, and max - min of one error row."""

    mean: float
    max: float
    range: float

    @classmethod
    def of(cls, errors: ArrayLike) -> ErrorSummary:
        """Summary of errors (N,) in display units; NaN entries are left out."""
        e = np.asarray(errors, dtype=np.float64)
        e = e[np.isfinite(e)]
        if e.size == 0:
            return cls(float("nan"), float("nan"), float("nan"))
        return cls(float(e.mean()), float(e[np.argmax(np.abs(e))]), float(e.max() - e.min()))


@dataclass(frozen=True)
class PolarErrorTable:
    """One of seed 000 Tables 3-5: r (mm), theta (deg), z (mm) rows over n dots."""

    r_mm: ErrorSummary
    theta_deg: ErrorSummary
    z_mm: ErrorSummary
    n: int


@dataclass(frozen=True, eq=False)
class ErrorArrows:
    """Data of the error-arrow plot (seed 000 Fig. 9-11).

    start: (N, 3) measured dots, metres; vector: (N, 3) from measured to nominal, metres;
    z_error: (N,) measured - nominal z, metres; colour: (N, 3) RGB in [0, 1], purple below
    the mean z error, yellow above.
    """

    start: NDArray[np.float64]
    vector: NDArray[np.float64]
    z_error: NDArray[np.float64]
    colour: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class VerificationReport:
    """Errors of N measured dots against their nominal positions.

    dr, dz: (N,) metres; dtheta: (N,) rad (NaN at the centre dot); euclidean: (N,) metres;
    table: all dots; per_height: (height m, table) per plate height; accuracy_percent:
    seed 002 Eq. 11-12; arrows: plot data.
    """

    dr: NDArray[np.float64]
    dtheta: NDArray[np.float64]
    dz: NDArray[np.float64]
    euclidean: NDArray[np.float64]
    table: PolarErrorTable
    per_height: tuple[tuple[float, PolarErrorTable], ...]
    accuracy_percent: float
    arrows: ErrorArrows


def circular_array_points(
    array: CircularDotArray,
    heights: Sequence[float] = SEED_HEIGHTS,
    centre_xy: ArrayLike = (0.0, 0.0),
) -> NDArray[np.float64]:
    """Nominal dots (len(heights) * N, 3) metres: the array about centre_xy at each height.

    The frame is the verification frame (z up along the home axis); heights default to the
    seed's 700, 800 and 900 mm.
    """
    xy = array.object_points()[:, :2] + np.asarray(centre_xy, dtype=np.float64)
    return np.vstack([np.column_stack([xy, np.full(len(xy), h)]) for h in heights])


def _polar(p: NDArray[np.float64], centre: NDArray[np.float64]):
    d = p[:, :2] - centre
    return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])


def _table(dr, dtheta, dz) -> PolarErrorTable:
    return PolarErrorTable(ErrorSummary.of(dr * 1e3), ErrorSummary.of(np.degrees(dtheta)),
                           ErrorSummary.of(dz * 1e3), len(dr))


def _arrows(measured, nominal, dz) -> ErrorArrows:
    rel = dz - dz.mean()
    scale = np.max(np.abs(rel)) if rel.size and np.max(np.abs(rel)) > 0 else 1.0
    s = (0.5 + 0.5 * rel / scale)[:, None]
    return ErrorArrows(measured.copy(), nominal - measured, dz.copy(),
                       (1 - s) * _PURPLE + s * _YELLOW)


def verify_points(
    measured: ArrayLike,
    nominal: ArrayLike,
    *,
    centre_xy: ArrayLike = (0.0, 0.0),
    origin: ArrayLike = (0.0, 0.0, 0.0),
    min_radius: float = 1e-6,
) -> VerificationReport:
    """Polar errors of measured dots (N, 3) against nominal dots (N, 3), metres, same frame.

    centre_xy: the home axis in that frame (the pole of the polar coordinates); origin: the
    point distances Eu are measured from for the accuracy percentage (the measuring device:
    the camera for the stereo rig, the base for the arm); theta is NaN for dots closer than
    min_radius to the axis. Plate heights are the distinct nominal z (to 1 mm).
    """
    meas = as_point_batch(measured, "measured")
    nom = as_point_batch(nominal, "nominal")
    if meas.shape != nom.shape:
        raise InvalidInputError(
            f"measured and nominal dots must pair up, got {meas.shape} and {nom.shape}"
        )
    centre = np.asarray(centre_xy, dtype=np.float64).reshape(2)
    r_m, th_m = _polar(meas, centre)
    r_n, th_n = _polar(nom, centre)
    dr, dz = r_m - r_n, meas[:, 2] - nom[:, 2]
    dtheta = np.angle(np.exp(1j * (th_m - th_n)))
    dtheta[(r_n < min_radius) | (r_m < min_radius)] = np.nan
    euclid = np.linalg.norm(meas - nom, axis=1)
    eu = np.linalg.norm(nom - np.asarray(origin, dtype=np.float64), axis=1)
    if np.any(eu <= 0):
        raise InvalidInputError("a nominal dot coincides with the origin of the accuracy ratio")
    levels = np.round(nom[:, 2], 3)
    per_height = tuple(
        (float(h), _table(dr[levels == h], dtheta[levels == h], dz[levels == h]))
        for h in np.unique(levels)
    )
    return VerificationReport(
        dr=dr, dtheta=dtheta, dz=dz, euclidean=euclid, table=_table(dr, dtheta, dz),
        per_height=per_height, accuracy_percent=float(100.0 * (1.0 - np.mean(euclid / eu))),
        arrows=_arrows(meas, nom, dz),
    )


def verify_stereo(
    points_r: ArrayLike, T_w_r: ArrayLike, nominal_w: ArrayLike, **kwargs
) -> VerificationReport:
    """Stereo rig verification (Table 3): dots triangulated in the right camera frame (N, 3)
    mapped to the world by T_w_r and compared with nominal_w (N, 3); the accuracy ratio is
    taken from the camera centre. kwargs as `verify_points` (centre_xy in the world)."""
    T = check_transform(T_w_r, "T_w_r")
    kwargs.setdefault("origin", T[:3, 3])
    return verify_points(transform_points(T, as_point_batch(points_r, "points_r")), nominal_w,
                         **kwargs)


def verify_arm(
    model: ArmModel, joints: ArrayLike, nominal_b: ArrayLike, **kwargs
) -> VerificationReport:
    """Kinematic verification (Table 4): the model's tool point at the joints (N, n) rad
    recorded at each dot, against the dots nominal_b (N, 3) in the base frame. Run it with the
    nominal and the calibrated model for before/after. kwargs as `verify_points`."""
    q = as_joint_batch(joints, len(model.joint_names), "joints")
    return verify_points(model.tool_points(q), nominal_b, **kwargs)


def hand_eye_chain_joints(
    points_r: ArrayLike,
    T_w_r: ArrayLike,
    T_b_w: ArrayLike,
    arm: KinematicArm,
    q0: ArrayLike | None = None,
) -> IKResult:
    """The hand-eye chain of Table 5 up to the arm: dots sensed in the stereo frame (N, 3) m
    go to the world (T_w_r), to the base (T_b_w) and through the arm's inverse kinematics to
    joints. Drive the arm to `.q`, mark the dots, and pass the marks (in the world) with the
    nominal dots to `verify_points`."""
    T = check_transform(T_b_w, "T_b_w") @ check_transform(T_w_r, "T_w_r")
    points_b = transform_points(T, as_point_batch(points_r, "points_r"))
    return arm.inverse_kinematics(points_b, None if q0 is None else np.asarray(q0, dtype=float))


@dataclass(frozen=True)
class BeforeAfter:
    """Two verifications of the same dots, e.g. before and after a calibration."""

    before: VerificationReport
    after: VerificationReport
