"""Integration calibration: the world-to-base transform T_b_w (seed 000 §3.4, §4.4).

Points Q^i known in the world frame (dots of the board on the constraint plate, from the
stereo rig's world frame) and in the robot base frame (the calibrated arm's tool point at the
joints recorded with the marker on each dot) give T_b_w by Eq. 16, p_b = T_b_w p_w. The
rigid fit (`fit_rigid`, SVD) is the answer; the seed's linear 12-parameter fit (Eq. 17) is run
beside it for comparison when the points span 3D, and its refusal is recorded when they lie
in one plane (a single plate height makes A_T rank 9 of 12). The summary document is
`io.integration_format.integration_to_dict`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import DegenerateDataError
from calbench.geometry.rigid import LinearFit, RigidFit, fit_affine_linear, fit_rigid
from calbench.geometry.se3 import nearest_rotation, rotation_angle
from calbench.robot.model import ArmModel, as_joint_batch


@dataclass(frozen=True)
class FitComparison:
    """The linear fit against the rigid one on the same points.

    rotation_diff_rad: angle between the rigid R and the rotation nearest the linear M;
    translation_diff_m: |t_linear - t_rigid|; rms_ratio: rms linear / rms rigid (the linear fit
    has 6 more free parameters, so it can be below 1 on the data it was fitted to);
    orthogonality_error, det: of the linear M.
    """

    rotation_diff_rad: float
    translation_diff_m: float
    rms_ratio: float
    orthogonality_error: float
    det: float


@dataclass(frozen=True, eq=False)
class IntegrationResult:
    """T_b_w (4, 4) from the rigid fit, with the evidence of both fits.

    rigid: the RigidFit (residuals (N,) metres, rms, cov); linear: the LinearFit, or None with
    linear_reason saying why (rank deficiency on planar points); comparison: FitComparison or
    None.
    """

    T_b_w: NDArray[np.float64]
    rigid: RigidFit
    linear: LinearFit | None
    linear_reason: str | None
    comparison: FitComparison | None


def _compare(rigid: RigidFit, linear: LinearFit) -> FitComparison:
    R_lin = nearest_rotation(linear.T_dst_src[:3, :3])
    R_rig = rigid.T_dst_src[:3, :3]
    return FitComparison(
        rotation_diff_rad=float(rotation_angle(R_lin @ R_rig.T)),
        translation_diff_m=float(np.linalg.norm(linear.T_dst_src[:3, 3] - rigid.T_dst_src[:3, 3])),
        rms_ratio=float(linear.rms / max(rigid.rms, 1e-300)),
        orthogonality_error=linear.orthogonality_error,
        det=linear.det,
    )


def calibrate_integration(
    points_w: ArrayLike, points_b: ArrayLike, weights: ArrayLike | None = None
) -> IntegrationResult:
    """T_b_w from points (N, 3) metres known in the world and in the base frame (seed 000
    Eq. 16-17). weights: (N,) for the rigid fit. The rigid fit needs 3 non-collinear points;
    the linear fit runs too when the world points are not coplanar."""
    rigid = fit_rigid(points_w, points_b, weights)
    try:
        linear = fit_affine_linear(points_w, points_b)
    except DegenerateDataError as exc:
        return IntegrationResult(rigid.T_dst_src, rigid, None, str(exc), None)
    return IntegrationResult(rigid.T_dst_src, rigid, linear, None, _compare(rigid, linear))


def calibrate_integration_from_joints(
    model: ArmModel, joints: ArrayLike, points_w: ArrayLike, weights: ArrayLike | None = None
) -> IntegrationResult:
    """§4.4 as the seed runs it: the marker is driven to each world dot points_w (N, 3), the
    joints (N, n) rad are recorded, and the calibrated model gives the dots in the base frame."""
    q = as_joint_batch(joints, len(model.joint_names), "joints")
    return calibrate_integration(points_w, model.tool_points(q), weights)
