"""Nominal and calibrated arm models from the seed papers.

Robonaut Unit A (seed 001, Tables 1-4; modified DH, A_i = Tx(a) Rx(alpha) Rz(theta) Tz(d)),
converted from cm and degrees to m and rad. The text extraction lost some symbols ('?'); what
was decided for each lost entry:

- alpha "??" / "-??" are +90 / -90 deg (the tables print "-90" elsewhere in the same row and
  the arm alternates its twists).
- theta "-??" of the wrist pitch in Table 1 is -90 deg (the calibrated tables give -95.58,
  -90.634, -88.780 for it).
- the wrist roll theta (Table 1 "?", Tables 2-4 lost) is 0 in every table.
- the neck pitch theta (Table 1 "???" with footnote "a slight head-tilt is more comfortable
  for teleoperation", Tables 2-4 lost) is 105 deg (90 deg plus a 15 deg tilt) in every table.
- the neck roll row is the fixed eye frame at the end of the 2-DOF neck (seed 001 footnote 2:
  q holds 7 arm and 2 neck joints): it is kept as a DH row whose joint reading is always 0,
  i.e. limits [0, 0]. Its theta changes from 0 (Table 1) to -90 deg (Table 2), as printed.
- Tables 3 and 4 ("daily" calibrations) give joint offsets only; the rest is Table 2's.
- the tool point (the sphere fixture in the hand frame) is not in the paper: (0.15, 0, 0.05) m,
  off the wrist yaw axis so that the wrist joints move it.
- joint limits are not in the paper (deg): shoulder roll, elbow roll, wrist roll +-180;
  shoulder pitch +-120; elbow pitch +-135; wrist pitch +-70; wrist yaw +-45; neck yaw +-90;
  neck pitch +-45.
The eye frame is the DH frame of the last neck row; its z axis is the neck pitch axis, so a
camera's optical frame needs its own fixed T_e_c on top of it (T_e_r for the right camera).

Kiwifruit arm (seed 000 Eq. 18): the paper gives no dimensions. Chosen so that the pick point
covers the measurement rig (plates at 700-900 mm above the base, a dot grid +-400 x +-300 mm
about the HOME point, every dot reachable): l1 = 0.30 m, l2 = l3 = 0.60 m; both four-bars are
parallelograms as designed (a2 = c2 = 0.08, b2 = l2; a3 = c3 = 0.06, b3 = l3), so link 3's
elevation follows motor 3 alone; g = 0; theta3_offset = -90 deg so that q = 0 is HOME (link 2
vertical, link 3 horizontal, gripper upright; pick point (0, 0.6, 0.9) m). Limits (deg):
theta1 +-90, theta2 [-35, 45], theta3 [-35, 35] (the linkage angle theta2 - theta3 stays in
[20, 170] deg, away from the folded positions).

RV-M1 (seed 002): L1 = 0.250 m, L2 = 0.160 m, L3 = 0.147 m (reach 557 mm, see rvm1.py); the
seed's ranges as (deg) waist [-150, 150] (300), shoulder [-30, 100] (130), elbow [-110, 0]
(110), wrist pitch [-90, 90] (180), wrist roll [-180, 180] (360).
"""

from __future__ import annotations

import numpy as np

from calbench.errors import InvalidInputError
from calbench.robot.dh import DHChain, DHJoint
from calbench.robot.kiwifruit import KiwifruitArm
from calbench.robot.rvm1 import RVM1Arm

_CM = 0.01
ROBONAUT_TOOL = (0.15, 0.0, 0.05)

_ARM_NAMES = (
    "shoulder_roll",
    "shoulder_pitch",
    "elbow_roll",
    "elbow_pitch",
    "wrist_roll",
    "wrist_pitch",
    "wrist_yaw",
)
_ARM_LIMITS_DEG = (180, 120, 180, 135, 180, 70, 45)
_NECK_NAMES = ("neck_yaw", "neck_pitch", "neck_roll")
_NECK_LIMITS_DEG = (90, 45, 0)

# Rows (theta deg, d cm, alpha deg, a cm), as the tables print them per joint.
_ARM_TABLE_1 = (
    (0.0, 30.48, -90.0, -6.35),
    (0.0, 0.0, 90.0, 6.35),
    (0.0, 36.83, -90.0, -5.08),
    (0.0, 0.0, 90.0, 5.08),
    (0.0, 36.83, -90.0, 0.0),
    (-90.0, 0.0, 90.0, 0.0),
    (0.0, -1.27, 0.0, 3.81),
)
_ARM_TABLE_2 = (
    (-8.444, 31.856, -90.0, -5.056),
    (-1.535, 0.0, 90.0, 5.056),
    (-2.013, 35.498, -90.0, -0.99),
    (-3.780, 0.0, 90.0, 0.99),
    (0.0, 35.498, -90.0, 0.0),
    (-95.58, 0.0, 90.0, 0.0),
    (4.227, -0.053, 0.0, 11.358),
)
_NECK_TABLE_1 = ((0.0, 28.575, 90.0, -5.08), (105.0, 0.0, 90.0, -11.96), (0.0, 2.92, 0.0, 0.0))
_NECK_TABLE_2 = (
    (-1.057, 28.292, 90.0, -6.773),
    (105.0, 0.0, 90.0, -12.667),
    (-90.0, 2.537, 0.0, 0.0),
)
# Daily calibrations: joint offsets (deg) of 7 arm + 3 neck rows; None = lost, Table 2's value.
_DAILY_THETAS = {
    3: (-1.70, 0.243, -0.149, 2.323, None, -90.634, 9.340, 0.601, None, -93.078),
    4: (0.186, 0.153, 0.404, 3.198, None, -88.780, 8.946, -0.121, None, -93.620),
}


def _chain(name: str, rows, names, limits_deg, tool=(0.0, 0.0, 0.0)) -> DHChain:
    joints = tuple(
        DHJoint(
            jn,
            np.radians(theta),
            d * _CM,
            a * _CM,
            np.radians(alpha),
            -np.radians(lim),
            np.radians(lim),
        )
        for jn, (theta, d, alpha, a), lim in zip(names, rows, limits_deg, strict=True)
    )
    return DHChain(name, joints, "modified", np.array(tool, dtype=np.float64))


def _with_thetas(chain: DHChain, thetas_deg) -> DHChain:
    p = chain.parameters.copy()
    for i, theta in enumerate(thetas_deg):
        if theta is not None:
            p[4 * i] = np.radians(theta)
    return chain.with_parameters(p)


def robonaut_arm_nominal() -> DHChain:
    """Robonaut Unit A right arm (chest to hand), as designed: seed 001 Table 1, 7 DOF."""
    return _chain("robonaut-a-right-arm", _ARM_TABLE_1, _ARM_NAMES, _ARM_LIMITS_DEG, ROBONAUT_TOOL)


def robonaut_arm_truth() -> DHChain:
    """Robonaut Unit A right arm after the full visual-kinematic calibration: Table 2."""
    return _chain("robonaut-a-right-arm", _ARM_TABLE_2, _ARM_NAMES, _ARM_LIMITS_DEG, ROBONAUT_TOOL)


def robonaut_neck_nominal() -> DHChain:
    """Robonaut Unit A neck (chest to eye frame), as designed: Table 1; the third row is fixed."""
    return _chain("robonaut-a-neck", _NECK_TABLE_1, _NECK_NAMES, _NECK_LIMITS_DEG)


def robonaut_neck_truth() -> DHChain:
    """Robonaut Unit A neck after the full calibration: Table 2."""
    return _chain("robonaut-a-neck", _NECK_TABLE_2, _NECK_NAMES, _NECK_LIMITS_DEG)


def robonaut_daily(table: int = 3) -> tuple[DHChain, DHChain]:
    """(arm, neck) after a 'daily' calibration: Table 2 with the joint offsets of Table 3 or 4."""
    if table not in _DAILY_THETAS:
        raise InvalidInputError(f"seed 001 has daily calibrations in Tables 3 and 4, not {table}")
    thetas = _DAILY_THETAS[table]
    return _with_thetas(robonaut_arm_truth(), thetas[:7]), _with_thetas(
        robonaut_neck_truth(), thetas[7:]
    )


def kiwifruit_arm_nominal() -> KiwifruitArm:
    """The kiwifruit harvesting arm of seed 000 Eq. 18, as designed (module docstring)."""
    parameters = {
        "l1": 0.30, "l2": 0.60, "l3": 0.60,
        "a2": 0.08, "b2": 0.60, "c2": 0.08,
        "a3": 0.06, "b3": 0.60, "c3": 0.06,
        "g1": 0.0, "g2": 0.0, "g3": 0.0,
        "theta1_offset": 0.0, "theta2_offset": 0.0, "theta3_offset": -0.5 * np.pi,
    }  # fmt: skip
    lower, upper = np.radians([-90.0, -35.0, -35.0]), np.radians([90.0, 45.0, 35.0])
    return KiwifruitArm.from_parameters("kiwifruit-arm", parameters, lower, upper)


def rvm1_nominal() -> RVM1Arm:
    """The Mitsubishi RV-M1 of seed 002 with its joint ranges (module docstring)."""
    parameters = {
        "L1": 0.250, "L2": 0.160, "L3": 0.147,
        "waist_offset": 0.0, "shoulder_offset": 0.0, "elbow_offset": 0.0,
        "wrist_pitch_offset": 0.0, "wrist_roll_offset": 0.0,
    }  # fmt: skip
    lower = np.radians([-150.0, -30.0, -110.0, -90.0, -180.0])
    upper = np.radians([150.0, 100.0, 0.0, 90.0, 180.0])
    return RVM1Arm.from_parameters("rvm1", parameters, lower, upper)
