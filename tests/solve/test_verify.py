"""Verification metrics: seed 000 Tables 3-5 conventions and seed 002 Eq. 11-12, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert, transform_points
from calbench.io.verification_format import (
    before_after_to_dict,
    error_summary_to_dict,
    verification_to_dict,
)
from calbench.robot.model import IKResult
from calbench.solve.repeatability import repeatability
from calbench.solve.verify import (
    BeforeAfter,
    ErrorSummary,
    circular_array_points,
    hand_eye_chain_joints,
    verify_arm,
    verify_points,
    verify_stereo,
)
from calbench.vision.targets import CircularDotArray


def test_summary_follows_table_3_signed_max_and_range():
    # Table 3's r row: mean -1.02, max -3.15, range 5.65 (errors from -3.15 to +2.50)
    s = ErrorSummary.of([-3.15, 2.50, -2.41])
    assert s.mean == pytest.approx(-1.02)
    assert s.max == pytest.approx(-3.15)
    assert s.range == pytest.approx(5.65)
    # Table 5's r row has the same extremes and a positive max when +3.15 dominates
    assert error_summary_to_dict(ErrorSummary.of([3.15, -2.5, 1.45])) == pytest.approx(
        {"mean": 0.7, "max": 3.15, "range": 5.65}
    )


def test_polar_errors_of_one_dot_by_hand():
    rep = verify_points([[0.102, 0.001, 0.699]], [[0.100, 0.0, 0.700]])
    assert rep.dr[0] * 1e3 == pytest.approx(np.hypot(102.0, 1.0) - 100.0)
    assert np.degrees(rep.dtheta[0]) == pytest.approx(np.degrees(np.arctan2(1.0, 102.0)))
    assert rep.dz[0] * 1e3 == pytest.approx(-1.0)
    assert rep.euclidean[0] * 1e3 == pytest.approx(np.sqrt(4 + 1 + 1))
    d = verification_to_dict(rep)
    assert set(d) >= {"r_mm", "theta_deg", "z_mm"}
    assert set(d["r_mm"]) == {"mean", "max", "range"}
    assert d["z_mm"]["max"] == pytest.approx(-1.0)


def test_theta_wraps_and_skips_the_centre_dot_about_an_offset_home():
    centre = (0.5, -0.2)
    nominal = [[0.5, -0.2, 0.8], [0.4, -0.2 - 1e-4, 0.8], [0.6, -0.2, 0.8]]
    # second dot: nominal just below -pi, measured just above +pi: a small error, not 2 pi
    measured = [[0.501, -0.2, 0.8], [0.4, -0.2 + 1e-4, 0.8], [0.6, -0.19, 0.8]]
    rep = verify_points(measured, nominal, centre_xy=centre)
    assert np.isnan(rep.dtheta[0])
    assert abs(rep.dtheta[1]) == pytest.approx(2e-4 / 0.1, rel=1e-3)
    assert rep.dtheta[2] == pytest.approx(np.arctan2(0.01, 0.1))
    assert rep.table.theta_deg.range == pytest.approx(
        np.degrees(rep.dtheta[2] - rep.dtheta[1])
    )


def test_per_height_tables_and_accuracy_percent():
    array = CircularDotArray(radii=(0.1,), counts=(4,), centre_dot=False)
    nominal = circular_array_points(array)
    assert nominal.shape == (12, 3)
    measured = nominal + [0.0, 0.0, 0.002]
    measured[nominal[:, 2] == 0.9, 2] += 0.001
    rep = verify_points(measured, nominal)
    heights = [h for h, _ in rep.per_height]
    assert heights == pytest.approx([0.7, 0.8, 0.9])
    assert rep.per_height[2][1].z_mm.mean == pytest.approx(3.0)
    assert rep.table.z_mm.range == pytest.approx(1.0)
    eu = np.linalg.norm(nominal, axis=1)
    assert rep.accuracy_percent == pytest.approx(100 * (1 - np.mean(rep.euclidean / eu)))
    one = verify_points([[0.0, 0.0, 1.01]], [[0.0, 0.0, 1.0]])
    assert one.accuracy_percent == pytest.approx(99.0)


def test_arrows_point_from_measured_to_nominal_coloured_by_z():
    nominal = np.array([[0.1, 0.0, 0.7], [0.0, 0.1, 0.7]])
    measured = nominal + [[0.001, 0.0, -0.002], [0.0, 0.001, 0.002]]
    arrows = verify_points(measured, nominal).arrows
    np.testing.assert_allclose(arrows.start + arrows.vector, nominal)
    assert arrows.colour[0, 2] > arrows.colour[1, 2]  # the lower dot purple (blue-ish)
    assert arrows.colour[1, 0] > arrows.colour[0, 0]  # the higher dot yellow (red-ish)


def test_stereo_verification_maps_camera_points_to_the_world():
    T_w_r = from_rotvec_t([0.0, np.pi, 0.0], [0.0, 0.0, 1.5])
    nominal_w = circular_array_points(CircularDotArray(), heights=(0.8,))
    points_r = transform_points(invert(T_w_r), nominal_w)
    rep = verify_stereo(points_r, T_w_r, nominal_w)
    assert np.max(rep.euclidean) < 1e-12
    assert rep.accuracy_percent == pytest.approx(100.0)


class _Slider:
    """A 3-axis Cartesian 'arm' whose tool point is q times a scale error."""

    name = "slider"
    joint_names = ("x", "y", "z")

    def __init__(self, scale: float) -> None:
        self.scale = scale

    def tool_points(self, q):
        return np.asarray(q) * self.scale

    def inverse_kinematics(self, points_b, q0=None):
        q = np.asarray(points_b) / self.scale
        return IKResult(q, np.ones(len(q), bool), np.zeros(len(q)), (None,) * len(q))


def test_hand_eye_chain_maps_sensed_dots_to_joints_and_marks_back():
    T_w_r = from_rotvec_t([0.0, np.pi, 0.0], [0.0, 0.0, 1.5])
    T_b_w = from_rotvec_t([0.0, 0.0, 0.3], [0.1, -0.2, 0.0])
    nominal_w = circular_array_points(CircularDotArray(), heights=(0.9,))
    sensed_r = transform_points(invert(T_w_r), nominal_w) + [0.0, 0.0, 0.002]
    ik = hand_eye_chain_joints(sensed_r, T_w_r, T_b_w, _Slider(1.0))
    marks_w = transform_points(invert(T_b_w), _Slider(1.0).tool_points(ik.q))
    rep = verify_points(marks_w, nominal_w)
    # 2 mm farther from the camera looking down means 2 mm lower on the plate
    assert rep.table.z_mm.mean == pytest.approx(-2.0)
    assert rep.table.r_mm.range == pytest.approx(0.0, abs=1e-9)


def test_arm_verification_before_and_after():
    nominal = circular_array_points(CircularDotArray(), heights=(0.7,))
    q = nominal.copy()
    before = verify_arm(_Slider(1.01), q, nominal)
    after = verify_arm(_Slider(1.0), q, nominal)
    assert before.table.z_mm.mean == pytest.approx(7.0)
    assert before.table.r_mm.max == pytest.approx(3.0)
    assert np.max(after.euclidean) < 1e-12
    d = before_after_to_dict(BeforeAfter(before, after))
    assert d["euclidean_rms_ratio"] < 1e-9


def test_repeatability_by_hand():
    base = np.array([[0.0, 0.0, 1.0], [0.0, 0.5, 0.0]])
    m = np.stack([base + [0.0, 0.0, 0.001], base - [0.0, 0.0, 0.001]])
    rep = repeatability(m)
    assert rep.mean_mm == pytest.approx(1.0)
    assert rep.max_mm == pytest.approx(1.0)
    assert rep.stability_percent == pytest.approx(100 * (1 - (0.001 + 0.002) / 2))
    with pytest.raises(InvalidInputError, match="K >= 2"):
        repeatability(base[None])


def test_mismatched_dots_are_refused():
    with pytest.raises(InvalidInputError, match="pair up"):
        verify_points(np.zeros((3, 3)) + 1, np.ones((2, 3)))
