"""Designed pose sets (solve/design.py) against random sets of N and 2N, by calibrating.

Two arms, the same protocol, the baseline in the same run:
- Robonaut (seed 001 Table 1 nominal, Table 2 truth, the presets' tool point), full variant,
  1 cm noise per axis, N = 40 (ANCHORS.md's pose-set anchor);
- the simulated kiwifruit arm (calbench.hardware.sim preset kiwifruit, module m1: nominal
  and perturbed true geometry, the true world-to-base pose), full variant, 1 mm noise, N = 10,
  candidates where the tool point is seen by both cameras of the module's rig.
Each draw: 1,500 uniform candidates within the joint limits (seeded per draw), an I-optimal
design of N from the nominal model; random sets of N and 2N drawn uniformly within the limits;
for each set, noisy tool points of the truth (synthetic_dataset), calibrate(..., "full") from
the nominal, and the RMS distance between calibrated and true tool points at 500 held-out
uniform configurations. Medians over draws; the design's predicted held-out RMS (linearised at
the nominal) against the measured one (root mean square over draws, the quantity predicted).
Then the certified floor (solve.design.design_bound) of any set of N from the same
candidates against random sets of 2N, and a third arm set: the hand-eye runner's designed
source, N = 30 from 4 N of the simulated Robonaut head's visible configurations.
Run: .venv/bin/python bench/bench_design.py [draws]

Measured here (15 draws, 2026-12-16): Robonaut designed / random N 0.755, / random 2N 1.221,
predicted / measured 1.042; the floor of any 40 is 1.188x (1,500 candidates) and 1.172x
(10,000) the random 80's, the greedy design 1.026-1.033x that floor. Kiwifruit designed /
random 2N 0.973, predicted / measured 0.945, floor / random 2N 0.89-0.94. Hand-eye runner
(5 draws): designed / random N 0.753, / random 2N 1.328, predicted / measured 0.933.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from calbench.geometry.se3 import from_rotvec_t, invert, transform_points
from calbench.hardware.sim import build_modules, get_module
from calbench.hardware.sim.sphere_rig import SimSphereFixture
from calbench.robot.model import ArmModel
from calbench.robot.presets import robonaut_arm_nominal, robonaut_arm_truth
from calbench.solve.design import (
    design_bound,
    design_configurations,
    design_model,
    heldout_rms,
    uniform_configurations,
)
from calbench.solve.identifiability import places_tool
from calbench.solve.kinematic import calibrate
from calbench.solve.kinematic_model import synthetic_dataset
from calbench.vision.camera import project_points


def heldout_error(result, truth: ArmModel, T_true: np.ndarray, q: np.ndarray) -> float:
    """RMS distance (m) between the calibrated and the true tool points at q (where the
    calibrated linkages close: a four-bar at the edge of its range may not)."""
    q = q[[places_tool(result.robot, qi[None]) for qi in q]]
    p_est = transform_points(result.T_m_b, result.robot.tool_points(q))
    p_true = transform_points(T_true, truth.tool_points(q))
    return float(np.sqrt(np.mean(np.sum((p_est - p_true) ** 2, axis=1))))


def run(name, nominal, truth, T_true, prior, sigma, n, draws, feasible=None, draw=None,
        n_candidates=1500) -> None:
    """draw(m, rng) -> (m, n_joints) configurations, default uniform within the limits where
    `feasible` holds."""
    if draw is None:
        def draw(m, rng):
            return uniform_configurations(nominal, m, rng, feasible)
    t0 = time.perf_counter()
    rows = {"designed N": [], "random N": [], "random 2N": []}
    predicted, predicted_random = [], []
    for d in range(draws):
        rng = np.random.default_rng([d, 11])
        model = design_model(nominal, draw(n_candidates, rng), "full")
        design = design_configurations(model, n, sigma=sigma)
        predicted.append(design.predicted_rms)
        predicted_random.append(heldout_rms(model, rng.choice(n_candidates, n, replace=False),
                                            sigma))
        held = draw(500, rng)
        sets = {"designed N": design.joints, "random N": draw(n, rng),
                "random 2N": draw(2 * n, rng)}
        for key, q in sets.items():
            ds = synthetic_dataset(truth, nominal, q, T_m_b=T_true, sigma=sigma,
                                   rng=rng, prior=prior)
            rows[key].append(heldout_error(calibrate(ds, "full"), truth, T_true, held))
    med = {k: float(np.median(v)) for k, v in rows.items()}
    rms_designed = float(np.sqrt(np.mean(np.square(rows["designed N"]))))
    pred = float(np.sqrt(np.mean(np.square(predicted))))
    # how many random configurations predict the designed set's error (median of 40 draws)
    rng = np.random.default_rng(5)
    need = next((m for m in range(n, min(4 * n, n_candidates // 2) + 1) if np.median(
        [heldout_rms(model, rng.choice(n_candidates, m, replace=False), sigma)
         for _ in range(40)])
        <= design.predicted_rms), None)
    print(f"\n{name}: N = {n}, sigma {sigma * 1e3:g} mm, {draws} draws, "
          f"{time.perf_counter() - t0:.0f} s")
    for k, v in med.items():
        print(f"  {k:11s} held-out RMS median {v * 1e3:7.3f} mm   "
              f"ratio to designed {v / med['designed N']:.2f}")
    print(f"  designed / random N  {med['designed N'] / med['random N']:.3f}   "
          f"designed / random 2N {med['designed N'] / med['random 2N']:.3f} "
          f"(target <= 1)")
    print(f"  predicted (designed) {pred * 1e3:.3f} mm vs measured RMS {rms_designed * 1e3:.3f}"
          f" mm: ratio {pred / rms_designed:.3f} (target 0.85-1.15); predicted random N "
          f"{np.median(predicted_random) * 1e3:.3f} mm")
    print(f"  a random set predicts the designed set's error at {need} configurations "
          f"({need / n:.2f} N; last draw's candidates)" if need else
          f"  a random set does not reach the designed set's predicted error by {4 * n}")


def floor_against_random_2n(nominal, sigma: float, n: int, feasible=None) -> None:
    """Whether any set of N can match random sets of 2N: the approximate I-optimal design's
    certified floor (solve.design.design_bound) from 1,500 and 10,000 candidates, against
    the predicted error of random sets of 2N from the same candidates, and the greedy
    design's distance from that floor."""
    for n_cand in (1500, 10000):
        rng = np.random.default_rng(99)
        model = design_model(nominal, uniform_configurations(nominal, n_cand, rng, feasible),
                             "full")
        t0 = time.perf_counter()
        bound = design_bound(model)
        t_bound = time.perf_counter() - t0
        greedy = design_configurations(model, n, sigma=sigma).predicted_rms
        r2 = np.median([heldout_rms(model, rng.choice(n_cand, 2 * n, replace=False), sigma)
                        for _ in range(50)])
        floor = bound.rms_floor(n, sigma)
        print(f"  {n_cand:5d} candidates: no set of {n} predicts below {floor * 1e3:.3f} mm "
              f"(certified, {t_bound:.1f} s); greedy {greedy * 1e3:.3f} mm = "
              f"{greedy / floor:.3f} of it; random sets of {2 * n} {r2 * 1e3:.3f} mm: "
              f"floor / random 2N {floor / r2:.3f} (a designed N matches random 2N only "
              f"if <= 1)")


def kiwifruit_visibility(spec):
    """feasible(q): the true tool point is in front of both cameras of the fixed rig and
    projects inside both images (20 px margin)."""
    T_r_w = invert(spec.T_w_r0)
    T_w_b = invert(spec.T_b_w)
    rig = spec.rig

    def feasible(q: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            p_b = spec.true_geometry.tool_points(q)
        ok = np.all(np.isfinite(p_b), axis=1)
        p_r = transform_points(T_r_w, transform_points(T_w_b, np.where(ok[:, None], p_b, 0.0)))
        for cam, T in ((rig.right, np.eye(4)), (rig.left, invert(rig.T_r_l))):
            p_c = transform_points(T, p_r)
            ok &= p_c[:, 2] > 0.05
            uv = project_points(cam, p_c)
            w, h = cam.image_size
            ok &= (uv[:, 0] > 20) & (uv[:, 0] < w - 20) & (uv[:, 1] > 20) & (uv[:, 1] < h - 20)
        return ok

    return feasible


def main() -> None:
    draws = int(sys.argv[1]) if len(sys.argv) > 1 else 15
    T_mb = from_rotvec_t([0.1, -0.2, 0.3], [0.5, -0.2, 1.0])
    run("Robonaut (seed 001 tables)", robonaut_arm_nominal(), robonaut_arm_truth(), T_mb, T_mb,
        0.01, 40, draws)
    floor_against_random_2n(robonaut_arm_nominal(), 0.01, 40)
    spec = build_modules("kiwifruit", 0)["m1"].spec
    run("kiwifruit (simulated module m1)", spec.nominal, spec.true_geometry,
        invert(spec.T_b_w), invert(spec.T_b_w_nominal), 0.001, 10, draws,
        kiwifruit_visibility(spec))
    floor_against_random_2n(spec.nominal, 0.001, 10, kiwifruit_visibility(spec))
    # the hand-eye runner's "designed" source: 4 N candidates from the head's prerecorded
    # configurations of the simulated Robonaut (where it sees the ball), sigma of its finder
    fixture = SimSphereFixture(get_module("robonaut", 100, "m1", camera_scale=0.5), 100)
    robo = fixture.module.spec
    run("Robonaut hand-eye runner (head-visible candidates)", robo.nominal, robo.true_geometry,
        T_mb, T_mb, 0.001, 30, max(draws // 3, 3),
        draw=lambda m, rng: fixture.configurations(m, int(rng.integers(2**31))),
        n_candidates=120)


if __name__ == "__main__":
    main()
