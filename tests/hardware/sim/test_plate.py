"""The measurement rig: marker dots on the constraint plate, measured as a technician does."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import invert, transform_points
from calbench.hardware.sim import build_modules
from calbench.hardware.sim.plate import ConstraintPlate, MarkerSpec, PlateSetting
from calbench.solve.kinematic import calibrate, evaluate
from calbench.solve.kinematic_model import KinematicDataset
from calbench.vision.targets import CircularDotArray


def test_marker_dots_are_measured_to_the_magnifier_resolution() -> None:
    plate = ConstraintPlate(setting=PlateSetting(height=0.9, tilt=(0.05, -0.02, 0.0)))
    rng = np.random.default_rng(0)
    tips_t = np.column_stack([rng.uniform(-0.3, 0.3, (200, 2)), rng.uniform(0.001, 0.009, 200)])
    tips_w = transform_points(plate.T_w_g(), tips_t)
    got = plate.mark_and_measure(tips_w, rng)
    err_t = transform_points(invert(plate.T_w_g()), got.points_w) - tips_t
    m = MarkerSpec()
    # Half a 100 um division of rounding plus the reading noise; the plate's flatness in z.
    assert np.abs(err_t[:, :2]).max() < m.division / 2 + 4.5 * m.reading_std
    assert np.abs(err_t[:, 2]).max() < m.dial_resolution / 2 + 4.5 * m.flatness_std
    assert np.std(err_t[:, :2]) == pytest.approx(np.hypot(m.reading_std, m.division / 12**0.5),
                                                 rel=0.2)


def test_a_marker_that_misses_the_plate_is_named() -> None:
    plate = ConstraintPlate()
    plate.mount(CircularDotArray(), PlateSetting(height=0.7))
    below = transform_points(plate.T_w_g(), [[0.0, 0.0, 0.002], [0.1, 0.0, -0.003]])
    with pytest.raises(InvalidInputError, match="marker dot 1: .*spring travel"):
        plate.mark_and_measure(below, np.random.default_rng(0))


@pytest.fixture
def kiwifruit():
    """A fresh module per test: tests power-cycle and move it (building one takes ~1 ms)."""
    return build_modules("kiwifruit", 0, speed_factor=1e6)["m1"]


def test_full_calibration_on_simulated_marks_predicts_the_true_tips(kiwifruit) -> None:
    samples = kiwifruit.kinematic_samples(60, np.random.default_rng(1))
    d = samples.dataset
    nominal_error = evaluate(d.robot, _with_points(d, samples.true_points)).fit.rms
    result = calibrate(d, "full")
    true_error = evaluate(result, _with_points(d, samples.true_points)).fit.rms
    assert nominal_error > 0.01
    assert true_error < 0.0001  # the marks are measured to ~0.1 mm


def test_verification_marks_of_the_calibrated_arm_land_on_the_circular_array(kiwifruit) -> None:
    samples = kiwifruit.kinematic_samples(60, np.random.default_rng(4))
    result = calibrate(samples.dataset, "full")
    array = CircularDotArray()
    kiwifruit.plate.mount(array, PlateSetting(height=0.7))
    rng = np.random.default_rng(5)
    errors = []
    for model, T_b_w in ((None, None), (result.robot, invert(result.T_m_b))):
        dots = kiwifruit.mark_dots(array.object_points()[:, :2], rng, model=model, T_b_w=T_b_w)
        assert len(dots.indices) >= 0.8 * array.n_points  # some of the outer ring is out of reach
        marked_t = transform_points(invert(kiwifruit.plate.T_w_g()), dots.marks.points_w)
        target = array.object_points()[dots.indices, :2]
        errors.append(np.linalg.norm(marked_t[:, :2] - target, axis=1))
    assert errors[0].mean() > 0.005  # nominal: centimetres off
    assert errors[1].max() < 0.001  # calibrated: within the measurement's 0.1 mm and more


def test_daily_calibration_recovers_the_encoder_shift_of_a_power_cycle(kiwifruit) -> None:
    before = kiwifruit.truth()
    old = before.encoder_offsets
    shift = kiwifruit.power_cycle() - old
    samples = kiwifruit.kinematic_samples(30, np.random.default_rng(2))
    d = samples.dataset
    daily = KinematicDataset(robot=before.robot, joints=d.joints, points=d.points,
                             T_m_b=invert(before.T_b_w), measurement_frame="world")
    result = calibrate(daily, "offsets")
    est = {p.name: p for p in result.parameters}
    for k, delta in enumerate(shift):
        p = est[f"theta{k + 1}_offset"]
        assert p.std < np.deg2rad(0.01)
        assert abs(p.estimate - p.nominal - delta) < 4 * p.std


def _with_points(d: KinematicDataset, points: np.ndarray) -> KinematicDataset:
    return KinematicDataset(robot=d.robot, joints=d.joints, points=points,
                            T_m_b=d.T_m_b, measurement_frame="world")
