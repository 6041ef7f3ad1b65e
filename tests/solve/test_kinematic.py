"""Kinematic calibration: truth recovery within the predicted std, variants, methods, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import chi2, norm

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, to_rotvec_t
from calbench.robot.dh import DHChain, DHJoint
from calbench.robot.presets import (
    kiwifruit_arm_nominal,
    robonaut_arm_nominal,
    robonaut_arm_truth,
    rvm1_nominal,
)
from calbench.solve.kinematic import (
    KinematicDataset,
    ParameterMask,
    calibrate,
    evaluate,
)
from calbench.solve.kinematic_model import BASE_NAMES, Layout, synthetic_dataset
from dh_reference import slow_tool_points
from shared_data import SHARED_DATA

SIGMA = 0.005  # m per axis, ANCHORS.md's set-up
T_MB = from_rotvec_t([0.1, -0.2, 0.3], [0.5, -0.2, 1.0])
ROSI = SHARED_DATA / "rosi-kinematic-2axis-positioner"


def _joints(arm, n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(arm.lower, arm.upper, (n, len(arm.joint_names)))


def _estimates(result) -> dict[str, tuple[float, float]]:
    return {p.name: (p.estimate, p.std) for p in result.parameters}


@pytest.fixture(scope="module")
def robonaut():
    """Seed 001 Table 1 nominal, Table 2 truth, 67 noisy configurations, 150 held out."""
    rng = np.random.default_rng(0)
    nominal, truth = robonaut_arm_nominal(), robonaut_arm_truth()
    train = synthetic_dataset(truth, nominal, _joints(truth, 67, rng), T_m_b=T_MB,
                              sigma=SIGMA, rng=rng, prior=np.eye(4))
    held = synthetic_dataset(truth, nominal, _joints(truth, 150, rng), T_m_b=T_MB)
    return nominal, truth, train, held


def test_full_recovers_every_identifiable_parameter_within_four_sigma(robonaut) -> None:
    nominal, truth, train, _ = robonaut
    result = calibrate(train, "full")
    # The gauge-fixed truth: the same solve on noise-free data of the true arm (the held
    # parameters are absorbed exactly by the base pose and the tool point).
    exact = synthetic_dataset(truth, nominal, train.joints, T_m_b=T_MB,
                              prior=np.eye(4))
    reference = calibrate(exact, "full")
    assert reference.fit.rms < 1e-9
    est, ref = _estimates(result), _estimates(reference)
    assert est.keys() == ref.keys()
    z = {name: abs(est[name][0] - ref[name][0]) / est[name][1] for name in est}
    assert max(z.values()) < 4.0, max(z.items(), key=lambda kv: kv[1])
    # sigma^2 from the residuals estimates the noise: 3N - P degrees of freedom
    assert result.fit.rms == pytest.approx(SIGMA * np.sqrt(3 * (201 - 30) / 201), rel=0.15)


def test_reported_std_matches_the_spread_over_seeds_on_an_independent_forward_model() -> None:
    """80 seeds of 67 configurations; the points come from plain 4x4 DH products
    (dh_reference), not from the solver's Layout.predict. The truth keeps the parameters the
    solver holds (the rank test) at nominal, so every freed parameter has a known true value,
    independent of the solver: the Table 2 arm, or the base pose T_MB."""
    nominal, table2 = robonaut_arm_nominal(), robonaut_arm_truth()
    rng = np.random.default_rng(10)
    q0 = _joints(table2, 67, rng)
    held = calibrate(KinematicDataset(robot=nominal, joints=q0,
                                      points=slow_tool_points(table2, q0, T_MB)), "full")
    params = np.where([n in held.unidentifiable for n in nominal.parameter_names],
                      nominal.parameters, table2.parameters)
    truth = nominal.with_parameters(params)
    true_value = dict(zip(nominal.parameter_names, params, strict=True))
    true_value.update(zip(BASE_NAMES, np.concatenate(to_rotvec_t(T_MB)), strict=True))
    n_seeds = 80
    errors, stds = [], []
    for _ in range(n_seeds):
        q = _joints(truth, 67, rng)
        points = slow_tool_points(truth, q, T_MB) + rng.normal(0.0, SIGMA, (len(q), 3))
        result = calibrate(KinematicDataset(robot=nominal, joints=q, points=points), "full")
        errors.append([p.estimate - true_value[p.name] for p in result.parameters])
        stds.append([p.std for p in result.parameters])
    names = [p.name for p in result.parameters]
    assert len(names) == 30
    spread = np.sqrt(np.mean(np.square(errors), axis=0))  # about the truth: bias counts
    ratio = spread / np.mean(stds, axis=0)
    # If the std is right, n * ratio^2 ~ chi2(n) for each parameter; at a family-wise 1 % over
    # the 30 parameters (0.033 % each, two-sided) chi2(80) gives ratio in [0.73, 1.29] (a std
    # 3x too large gives 0.33)
    a = 0.01 / len(names)
    lo, hi = np.sqrt(chi2.ppf([a / 2, 1 - a / 2], n_seeds) / n_seeds)
    bad = {n: round(r, 2) for n, r in zip(names, ratio, strict=True) if not lo < r < hi}
    assert not bad, (lo, hi, bad)
    # unbiased: each mean error within 3.6 standard errors (the same family-wise 1 %)
    z = np.mean(errors, axis=0) / (np.mean(stds, axis=0) / np.sqrt(n_seeds))
    assert np.max(np.abs(z)) < norm.ppf(1 - a / 2), names[int(np.argmax(np.abs(z)))]


@pytest.mark.parametrize(
    ("make", "held"),
    [
        # l1, g3 and theta1 go to the base pose; a3, b3, c3 only turn the gripper; at the
        # nominal both four-bars are parallelograms, where c2 acts like a2 and b2
        (kiwifruit_arm_nominal, {"l1", "g3", "theta1_offset", "a3", "b3", "c3", "c2"}),
        # the waist offset goes to the base pose; the marker sits on the wrist roll axis
        (rvm1_nominal, {"waist_offset", "wrist_roll_offset"}),
    ],
)
def test_full_recovers_the_kiwifruit_and_rvm1_arms(make, held) -> None:
    rng = np.random.default_rng(4)
    nominal = make()
    truth = nominal.with_parameters(nominal.parameters
                                    + rng.normal(0.0, 0.005, nominal.parameters.size))
    joints = _joints(nominal, 80, rng)
    joints = joints[[_closes(truth, q) for q in joints]][:60]  # where the linkages assemble
    assert len(joints) == 60
    T = from_rotvec_t([0.02, -0.01, 0.03], [0.1, 0.2, -0.9])
    sigma = 0.0005
    data = synthetic_dataset(truth, nominal, joints, T_m_b=T, sigma=sigma, rng=rng,
                             prior=np.eye(4))
    result = calibrate(data, "full")
    assert set(result.unidentifiable) == held
    reference = calibrate(synthetic_dataset(truth, nominal, joints, T_m_b=T,
                                            prior=np.eye(4)), "full")
    assert reference.fit.rms < 0.01 * sigma  # held parameters absorbed (to first order: c2)
    est, ref = _estimates(result), _estimates(reference)
    z = {name: abs(est[name][0] - ref[name][0]) / est[name][1] for name in est}
    assert max(z.values()) < 4.0, max(z.items(), key=lambda kv: kv[1])
    assert evaluate(nominal, data).fit.rms > 100 * result.fit.rms


def test_full_predicts_held_out_configurations_near_the_noise_floor(robonaut) -> None:
    nominal, _, train, held = robonaut
    result = calibrate(train, "full")
    before = evaluate(nominal, held, T_m_b=T_MB)
    after = evaluate(result, held)
    # 30 parameters from 201 equations: the prediction error is about
    # sigma * sqrt(3 * 30 / 201) = 3.3 mm RMS; allow 1.5x for the spread of the set-up
    floor = SIGMA * np.sqrt(3 * 30 / 201)
    assert after.fit.rms < 1.5 * floor
    assert before.fit.rms > 20 * after.fit.rms


def test_offsets_variant_recovers_encoder_offsets_on_a_correct_geometry() -> None:
    rng = np.random.default_rng(1)
    truth = robonaut_arm_truth()
    shift = np.zeros(truth.parameters.size)
    shift[truth.offset_parameter_indices] = rng.normal(0.0, 0.03, 7)
    drifted = truth.with_parameters(truth.parameters + shift)  # the encoders after a power cycle
    data = synthetic_dataset(drifted, truth, _joints(truth, 40, rng), T_m_b=T_MB,
                             sigma=SIGMA, rng=rng)
    result = calibrate(data, "offsets")
    assert result.unidentifiable == ()
    assert len(result.parameters) == 7
    np.testing.assert_array_equal(result.T_m_b, T_MB)  # the base is held
    for p, k in zip(result.parameters, truth.offset_parameter_indices, strict=True):
        assert p.name == f"joints[{k // 4}].theta_offset"
        assert abs(p.estimate - drifted.parameters[k]) < 4 * p.std
    assert result.fit.rms == pytest.approx(SIGMA * np.sqrt(3), rel=0.2)


def test_ties_keep_symmetric_parameters_equal(robonaut) -> None:
    _, _, train, _ = robonaut
    ties = [("joints[2].d", "joints[4].d"), ("joints[1].a", "-joints[2].a")]
    result = calibrate(train, "full", ties=ties)
    est = _estimates(result)
    assert est["joints[2].d"][0] == pytest.approx(est["joints[4].d"][0], abs=1e-12)
    assert est["joints[1].a"][0] - 0.0635 == pytest.approx(-(est["joints[2].a"][0] + 0.0508),
                                                           abs=1e-12)
    free = calibrate(train, "full")
    assert len(result.parameters) == len(free.parameters)  # each tie still lists both names
    assert result.fit.rms >= free.fit.rms - 1e-12  # a constraint cannot fit better


def test_gauss_newton_and_finite_differences_reach_the_lm_solution(robonaut) -> None:
    _, _, train, _ = robonaut
    lm = calibrate(train, "full")
    for method in ("gauss-newton", "lm-fd"):
        other = calibrate(train, "full", method=method)
        assert other.fit.rms == pytest.approx(lm.fit.rms, rel=1e-6)
        np.testing.assert_allclose(
            [p.estimate for p in other.parameters], [p.estimate for p in lm.parameters],
            atol=1e-5)


def test_nelder_mead_minimises_the_sum_of_distances() -> None:
    rng = np.random.default_rng(2)
    truth = robonaut_arm_truth()
    shift = np.zeros(truth.parameters.size)
    shift[truth.offset_parameter_indices] = rng.normal(0.0, 0.02, 7)
    data = synthetic_dataset(truth.with_parameters(truth.parameters + shift), truth,
                             _joints(truth, 30, rng), T_m_b=T_MB, sigma=SIGMA,
                             rng=rng)
    lm = calibrate(data, "offsets")
    nm = calibrate(data, "offsets", method="nelder-mead")
    assert nm.method == "nelder-mead"
    # Nelder-Mead minimises sum |r_i|, least squares sum |r_i|^2: each wins on its own cost
    assert nm.evaluation.errors.sum() <= lm.evaluation.errors.sum() * (1 + 1e-6)
    assert lm.fit.rms <= nm.fit.rms * (1 + 1e-9)
    assert nm.fit.mean < 2 * lm.fit.mean


def test_robust_loss_down_weights_gross_outliers(robonaut) -> None:
    nominal, truth, train, held = robonaut
    points = train.points.copy()
    bad = [3, 17, 40]
    points[bad] += np.array([0.15, -0.1, 0.2])
    spoiled = KinematicDataset(robot=nominal, joints=train.joints, points=points)
    linear = calibrate(spoiled, "full")
    robust = calibrate(spoiled, "full", loss="huber")
    assert set(robust.down_weighted) == {train.ids[i] for i in bad}
    assert evaluate(robust, held).fit.rms < 0.5 * evaluate(linear, held).fit.rms


def test_custom_mask_frees_only_the_named_parameters(robonaut) -> None:
    _, _, train, _ = robonaut
    names = ("joints[2].d", "joints[4].d", "T_measurement_base.t[2]")
    result = calibrate(train, ParameterMask(names, name="lengths"))
    assert result.variant == "lengths"
    assert {p.name for p in result.parameters} == set(names)


def test_evaluate_of_a_result_reproduces_its_fit(robonaut) -> None:
    _, _, train, _ = robonaut
    result = calibrate(train, "full")
    again = evaluate(result, train)
    assert again.fit.rms == pytest.approx(result.fit.rms, rel=1e-12)
    np.testing.assert_allclose(again.residuals, result.evaluation.residuals, atol=1e-12)


@pytest.mark.usefixtures("shared_data")
def test_full_calibration_fits_the_real_positioner_as_well_as_the_reference() -> None:
    doc = json.loads((ROSI / "calbench_kinematic_dataset.json").read_text())
    ref = json.loads((ROSI / "reference_results.json").read_text())
    ref = ref["point_only_fit_of_calbench_kinematic_dataset"]["result"]["with_dh_params"]
    rb = doc["robot"]
    robot = DHChain(rb["name"], tuple(
        DHJoint(j["name"], j["theta_offset"], j["d"], j["a"], j["alpha"], j["lower"], j["upper"])
        for j in rb["joints"]), rb["convention"], np.array(rb["tool"]))
    data = KinematicDataset(
        robot=robot, joints=np.array([s["joints"] for s in doc["samples"]]),
        points=np.array([s["point"] for s in doc["samples"]]),
        T_m_b=np.array(doc["T_measurement_base"]))
    assert evaluate(robot, data).fit.rms > 0.13  # the 136 mm prior
    result = calibrate(data, "full")
    assert result.fit.n == 205
    assert result.fit.rms <= ref["rms_mm"] * 1e-3 * (1 + 1e-6)
    assert result.fit.mean <= ref["mean_mm"] * 1e-3 * (1 + 1e-6)
    # a two-joint positioner: theta/d of joint 1 go to the base, all of joint 2 to the tool
    assert set(result.unidentifiable) == {
        "joints[0].theta_offset", "joints[0].d", "joints[1].theta_offset", "joints[1].d",
        "joints[1].a", "joints[1].alpha"}


# --- bad input ------------------------------------------------------------------------------
def _small(n: int = 20, seed: int = 3) -> KinematicDataset:
    rng = np.random.default_rng(seed)
    arm = robonaut_arm_nominal()
    return synthetic_dataset(arm, arm, _joints(arm, n, rng), T_m_b=T_MB,
                             sigma=0.001, rng=rng)


def test_nan_joint_reading_names_the_sample() -> None:
    data = _small()
    joints = data.joints.copy()
    joints[4, 2] = np.nan
    with pytest.raises(InvalidInputError, match="sample 's004'.*NaN"):
        KinematicDataset(robot=data.robot, joints=joints, points=data.points)


def test_wrong_number_of_joints_is_refused() -> None:
    data = _small()
    with pytest.raises(InvalidInputError, match=r"joints must have shape \(N, 7\)"):
        KinematicDataset(robot=data.robot, joints=data.joints[:, :6], points=data.points)


def test_fewer_equations_than_identifiable_parameters_is_degenerate() -> None:
    data = _small(8)  # 24 equations for 30 parameters
    with pytest.raises(DegenerateDataError, match="24 equations, too few for the 30 identifiable"):
        calibrate(data, "full")
    assert len(calibrate(data, "offsets").parameters) == 7  # 7 offsets are fine


def test_samples_all_in_one_configuration_are_degenerate() -> None:
    data = _small()
    joints = np.repeat(data.joints[:1], data.n_samples, axis=0)
    same = KinematicDataset(robot=data.robot, joints=joints, points=data.points)
    with pytest.raises(DegenerateDataError, match="same joint configuration"):
        calibrate(same, "offsets")


@pytest.mark.parametrize(
    ("variant", "options", "match"),
    [
        ("everything", {}, "unknown variant 'everything'"),
        (ParameterMask(("joints[9].d",)), {}, "unknown parameter 'joints\\[9\\].d'"),
        ("full", {"method": "simplex"}, "unknown method 'simplex'"),
        ("full", {"loss": "l1"}, "unknown loss 'l1'"),
        ("full", {"ties": [("joints[2].d",)]}, "two or more"),
    ],
)
def test_bad_options_are_refused(variant, options, match) -> None:
    with pytest.raises(InvalidInputError, match=match):
        calibrate(_small(), variant, **options)


def _closes(arm, q: np.ndarray) -> bool:
    try:
        with np.errstate(invalid="ignore"):
            return bool(np.all(np.isfinite(arm.tool_points(q[None]))))
    except InvalidInputError:
        return False


def test_joints_where_the_nominal_linkage_does_not_close_are_named() -> None:
    nominal = kiwifruit_arm_nominal()
    p = nominal.parameters.copy()
    p[list(nominal.parameter_names).index("c2")] = 0.05  # no longer a parallelogram
    arm = nominal.with_parameters(p)
    rng = np.random.default_rng(5)
    joints = _joints(arm, 60, rng)
    closes = np.array([_closes(arm, q) for q in joints])
    assert closes.sum() >= 20 and not closes.all()
    first_open = int(np.flatnonzero(~closes)[0])
    keep = np.flatnonzero(closes)[:20]
    spoiled = KinematicDataset(robot=arm, joints=joints[np.r_[keep[:5], first_open, keep[5:]]],
                               points=np.zeros((21, 3)))
    with pytest.raises(InvalidInputError, match="sample 's005'.*gives no tool point"):
        calibrate(spoiled, "full")


def test_analytic_jacobian_of_the_open_chain_matches_finite_differences(
    assert_jacobian_matches_finite_differences,
) -> None:
    data = _small(6)
    layout = Layout(data, T_MB)
    x = np.random.default_rng(6).normal(0.0, 0.05, len(layout.candidates))  # base turned too
    assert_jacobian_matches_finite_differences(layout, x)
