"""Designed pose sets: the Woodbury scores, the design's claims, and the measured error."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, transform_points
from calbench.hardware.sim import build_modules
from calbench.robot.presets import robonaut_arm_nominal
from calbench.solve import design as D
from calbench.solve.identifiability import places_tool
from calbench.solve.kinematic import calibrate
from calbench.solve.kinematic_model import synthetic_dataset


@pytest.fixture(scope="module")
def kiwi():
    spec = build_modules("kiwifruit", 0)["m1"].spec
    rng = np.random.default_rng(3)
    model = D.design_model(spec.nominal, D.uniform_configurations(spec.nominal, 800, rng))
    return spec, model


@pytest.mark.parametrize("criterion", D.CRITERIA)
def test_woodbury_gains_match_the_criterion_recomputed(kiwi, criterion: str) -> None:
    _, model = kiwi
    J = model.blocks
    A = np.einsum("mip,miq->pq", J[:20], J[:20])

    def crit(A):
        return (np.trace(np.linalg.solve(A, model.M_h)) if criterion == "I"
                else -np.linalg.slogdet(A)[1])

    A_inv = np.linalg.inv(A)
    add = D._gains(J[20:23], A_inv, model.M_h, criterion, 1.0)
    drop = D._gains(J[:3], A_inv, model.M_h, criterion, -1.0)
    for k in range(3):
        assert add[k] == pytest.approx(crit(A) - crit(A + J[20 + k].T @ J[20 + k]), rel=1e-8)
        assert drop[k] == pytest.approx(crit(A) - crit(A - J[k].T @ J[k]), rel=1e-8)
    np.testing.assert_allclose(D._update(A_inv, J[25], 1.0),
                               np.linalg.inv(A + J[25].T @ J[25]), rtol=1e-8, atol=1e-10)


def test_a_design_is_within_the_limits_and_beats_random_sets_of_twice_its_size(kiwi) -> None:
    spec, model = kiwi
    rng = np.random.default_rng(5)
    d = D.design_configurations(model, 10, sigma=0.001)
    assert len(set(d.indices.tolist())) == 10
    assert np.all(d.joints >= spec.nominal.lower) and np.all(d.joints <= spec.nominal.upper)
    assert d.predicted_rms == pytest.approx(D.heldout_rms(model, d.indices, 0.001))
    random_2n = np.median([D.heldout_rms(model, rng.choice(800, 20, replace=False), 0.001)
                           for _ in range(40)])
    assert d.predicted_rms < random_2n  # measured: 0.95x the median of random sets of 2N
    d_opt = D.design_configurations(model, 10, sigma=0.001, criterion="D")
    assert d_opt.predicted_rms < 1.2 * random_2n


@pytest.fixture(scope="module")
def robonaut():
    robot = robonaut_arm_nominal()
    rng = np.random.default_rng(0)
    return D.design_model(robot, D.uniform_configurations(robot, 1500, rng)), rng


def test_robonaut_anchor_designed_set_predicts_a_quarter_below_random_sets(robonaut) -> None:
    """ANCHORS.md: greedy I-optimal from 1,500 uniform candidates, full variant, 1 cm, N = 40:
    23-25 % below random sets of the same size (7.8 mm against 10.2 mm)."""
    model, rng = robonaut
    d = D.design_configurations(model, 40, sigma=0.01, exchange_passes=1)
    random = np.median([D.heldout_rms(model, rng.choice(1500, 40, replace=False), 0.01)
                        for _ in range(30)])
    assert 0.0075 < d.predicted_rms < 0.0083
    assert 0.72 < d.predicted_rms / random < 0.82


def test_bound_finds_the_known_optimum_of_a_straight_line_fit() -> None:
    """y = a + b x on x in [-1, 1], held-out error averaged over the candidates: every
    symmetric design has M = diag(1, E[x^2]), so phi* = M_h[0, 0] + M_h[1, 1], reached with
    half the weight at each end (E[x^2] = 1)."""
    x = np.linspace(-1.0, 1.0, 201)
    blocks = np.zeros((x.size, 3, 2))
    blocks[:, 0, 0], blocks[:, 0, 1] = 1.0, x
    M_h = np.einsum("mip,miq->pq", blocks, blocks) / x.size
    model = D.DesignModel(x[:, None], blocks, ("a", "b"), M_h, "line")
    b = D.design_bound(model, gap=1e-4)
    optimum = M_h[0, 0] + M_h[1, 1]
    assert b.lower <= optimum <= b.phi
    assert b.phi == pytest.approx(optimum, rel=1e-4)
    assert b.weights[np.abs(x) > 0.95].sum() > 0.99


def test_no_design_beats_the_bound_and_the_greedy_one_is_near_it(kiwi, robonaut) -> None:
    for model, n, sigma in ((kiwi[1], 10, 0.001), (robonaut[0], 40, 0.01)):
        b = D.design_bound(model)
        d = D.design_configurations(model, n, sigma=sigma)
        assert 0 <= b.phi - b.lower <= 0.01 * b.phi
        assert b.rms_floor(n, sigma) <= d.predicted_rms < 1.1 * b.rms_floor(n, sigma)


def test_robonaut_no_set_of_n_predicts_the_error_of_random_sets_of_2n(robonaut) -> None:
    """Issue 10's target (a designed N as good as a random 2N) is out of reach on seed 001's
    arm: even the approximate design's floor at N = 40 (7.8 mm) lies above the median
    random set of 80 (6.5 mm)."""
    model, rng = robonaut
    floor = D.design_bound(model).rms_floor(40, 0.01)
    random_2n = np.median([D.heldout_rms(model, rng.choice(1500, 80, replace=False), 0.01)
                           for _ in range(30)])
    assert floor > 1.1 * random_2n


def test_measured_error_of_a_designed_set_is_the_predicted_one_and_beats_random() -> None:
    """Calibrating (not only predicting) on the simulated kiwifruit arm, 10 draws. The squared
    held-out error of one draw has a relative std of about sqrt(2/14) (14 parameters), so the
    RMS over 10 draws is within 0.8-1.25 of its expectation at 3 sigma."""
    spec = build_modules("kiwifruit", 0)["m1"].spec
    T = from_rotvec_t([0.02, -0.01, 0.03], [0.0, -0.45, -0.8])
    sigma, n = 0.001, 10
    measured, random, predicted = [], [], []
    for k in range(10):
        rng = np.random.default_rng([k, 2])
        model = D.design_model(spec.nominal, D.uniform_configurations(spec.nominal, 600, rng))
        d = D.design_configurations(model, n, sigma=sigma, exchange_passes=1)
        held = D.uniform_configurations(spec.nominal, 300, rng)
        for q, out in ((d.joints, measured), (D.uniform_configurations(spec.nominal, n, rng),
                                              random)):
            ds = synthetic_dataset(spec.true_geometry, spec.nominal, q, T_m_b=T,
                                   sigma=sigma, rng=rng, prior=T)
            res = calibrate(ds, "full")
            h = held[[places_tool(res.robot, qi[None]) for qi in held]]
            e = (transform_points(res.T_m_b, res.robot.tool_points(h))
                 - transform_points(T, spec.true_geometry.tool_points(h)))
            out.append(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        predicted.append(d.predicted_rms)
    ratio = np.sqrt(np.mean(np.square(predicted))) / np.sqrt(np.mean(np.square(measured)))
    assert 0.8 < ratio < 1.25
    assert np.median(measured) < 0.75 * np.median(random)  # measured: 0.46x


def test_a_design_with_a_count_per_group_keeps_it_and_costs_little(kiwi) -> None:
    _, model = kiwi
    groups = np.arange(len(model.joints)) % 3
    free = D.design_configurations(model, 12, sigma=0.001)
    capped = D.design_configurations(model, 12, sigma=0.001, groups=groups, per_group=4)
    assert np.bincount(groups[capped.indices], minlength=3).tolist() == [4, 4, 4]
    assert capped.predicted_rms < 1.2 * free.predicted_rms
    with pytest.raises(InvalidInputError, match="at most 3 of each of 3 groups"):
        D.design_configurations(model, 12, groups=groups, per_group=3)


def test_too_few_configurations_or_an_unknown_criterion_is_refused(kiwi) -> None:
    _, model = kiwi
    with pytest.raises(InvalidInputError, match="ask for at least 5"):
        D.design_configurations(model, 4)
    with pytest.raises(InvalidInputError, match="criterion"):
        D.design_configurations(model, 10, criterion="A")
