"""Kinematic calibration on the Robonaut-size problem of ANCHORS.md, against named baselines.

Set-up: a 7-DOF arm (seed 001 Table 1 as the nominal, Table 2 as the truth, modified DH, the
presets' tool point), 67 random configurations within the joint limits, every parameter and
the base pose free, 5 mm Gaussian noise per axis, 150 held-out configurations scored against
the noise-free truth. Same data, same run, for each method:

1. calbench LM, analytic Jacobian (calibrate(method="lm")), on the identifiable parameters;
2. scipy least_squares with 2-point finite differences, same parameters ("lm-fd");
3. scipy least_squares with finite differences on all 37 parameters (no identifiability);
4. Gauss-Newton, seed 000 Eq. 24 ("gauss-newton");
5. Nelder-Mead on the sum of distances, seed 001 ("nelder-mead"), scipy's default budget
   (200 n evaluations) and 4000 n.

Then the held-out RMS over repeated noise draws against the Cramér-Rao floor
(identifiability.cramer_rao_floor at the truth), for 'full' and for 'offsets' (the encoders
shifted on a correct geometry, base known). Solve times are medians of repeats; "cold" clears
the cache of the structural rank test (what the first calibration of an arm pays).
Run: .venv/bin/python bench/bench_kinematic.py
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import least_squares

from calbench.geometry.se3 import from_rotvec_t
from calbench.robot.dh import DHChain
from calbench.robot.presets import robonaut_arm_nominal, robonaut_arm_truth
from calbench.solve import identifiability
from calbench.solve.identifiability import cramer_rao_floor
from calbench.solve.kinematic import calibrate, evaluate
from calbench.solve.kinematic_methods import Problem
from calbench.solve.kinematic_model import Layout, free_groups, group_matrix, synthetic_dataset

SIGMA = 0.005
N_TRAIN, N_HELD, N_DRAWS = 67, 150, 300
T_MB = from_rotvec_t([0.1, -0.2, 0.3], [0.5, -0.2, 1.0])


def median_seconds(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        out = fn()
        times.append(out.solve_seconds)
    return float(np.median(times)), out


def fd_all_parameters(data) -> tuple[float, int, object]:
    """least_squares with finite differences on every candidate, from the rigid-fit base."""
    from calbench.solve.kinematic import _initial_base  # the same start as calibrate

    layout = Layout(data, data.T_m_b)
    _, groups = free_groups(layout, "full")
    layout = Layout(data, _initial_base(data, set(layout.candidates)))
    problem = Problem(layout, group_matrix(groups, len(layout.candidates)))
    t = time.perf_counter()
    res = least_squares(problem.residual, np.zeros(len(groups)), jac="2-point", method="lm",
                        x_scale="jac")
    seconds = time.perf_counter() - t
    return seconds, problem.n_residuals, problem.state(res.x)


def main() -> None:
    rng = np.random.default_rng(0)
    nominal, truth = robonaut_arm_nominal(), robonaut_arm_truth()
    q = rng.uniform(nominal.lower, nominal.upper, (N_TRAIN, 7))
    q_held = rng.uniform(nominal.lower, nominal.upper, (N_HELD, 7))
    held = synthetic_dataset(truth, nominal, q_held, T_m_b=T_MB)
    data = synthetic_dataset(truth, nominal, q, T_m_b=T_MB, sigma=SIGMA, rng=rng,
                             prior=np.eye(4))
    # the gauge-fixed truth (unidentifiable parameters at nominal), for the floor
    exact = calibrate(synthetic_dataset(truth, nominal, q, T_m_b=T_MB,
                                        prior=np.eye(4)))
    gt, T_gt = exact.robot, exact.T_m_b
    floor = cramer_rao_floor(synthetic_dataset(gt, gt, q, T_m_b=T_gt),
                             synthetic_dataset(gt, gt, q_held, T_m_b=T_gt), SIGMA)

    print(f"Robonaut arm, {N_TRAIN} configurations, {SIGMA * 1e3:.0f} mm noise, "
          f"{N_HELD} held out; nominal error on held out "
          f"{evaluate(nominal, held, T_m_b=T_MB).fit.rms * 1e3:.1f} mm RMS")
    result = calibrate(data)
    print(f"identifiable: {len({p.name for p in result.parameters})} of "
          f"{len(result.parameters) + len(result.unidentifiable)}; held: "
          f"{', '.join(result.unidentifiable)}")
    standard = DHChain("standard", nominal.joints, "standard", nominal.tool)
    std_result = calibrate(synthetic_dataset(standard, standard, q, T_m_b=T_MB,
                                             sigma=SIGMA, rng=rng, prior=np.eye(4)))
    print(f"same table read as standard DH: {len(std_result.parameters)} of "
          f"{len(std_result.parameters) + len(std_result.unidentifiable)}; held: "
          f"{', '.join(std_result.unidentifiable)}")
    print(f"Cramér-Rao floor, held-out RMS: full {floor * 1e3:.3f} mm (ANCHORS' set-up: 3.86)")

    print(f"\n{'method':44s} {'solve ms':>9s} {'evals':>7s} {'held-out mm':>12s} {'/floor':>7s}")

    def row(name: str, seconds: float, evals: int, rms: float) -> None:
        print(f"{name:44s} {seconds * 1e3:9.2f} {evals:7d} {rms * 1e3:12.3f} {rms / floor:7.3f}")

    def cold():
        identifiability._STRUCTURAL.clear()
        return calibrate(data)

    t_lm, r_lm = median_seconds(lambda: calibrate(data), 30)
    t_cold, _ = median_seconds(cold, 30)
    row("calbench LM, analytic Jacobian", t_lm, r_lm.evaluations, evaluate(r_lm, held).fit.rms)
    row("  same, cold (structural rank test included)", t_cold, r_lm.evaluations,
        evaluate(r_lm, held).fit.rms)
    t_fd, r_fd = median_seconds(lambda: calibrate(data, method="lm-fd"), 5)
    row("least_squares, finite differences", t_fd, r_fd.evaluations,
        evaluate(r_fd, held).fit.rms)
    t_all, n_all, st = fd_all_parameters(data)
    rms_all = evaluate(st.robot, held, T_m_b=st.T_m_b).fit.rms
    row("least_squares, finite differences, all 37", t_all, n_all, rms_all)
    t_gn, r_gn = median_seconds(lambda: calibrate(data, method="gauss-newton"), 10)
    row("Gauss-Newton (seed 000 Eq. 24)", t_gn, r_gn.evaluations, evaluate(r_gn, held).fit.rms)
    r_nm = calibrate(data, method="nelder-mead")
    row("Nelder-Mead, sum of distances, 200n", r_nm.solve_seconds, r_nm.evaluations,
        evaluate(r_nm, held).fit.rms)
    r_nm4 = calibrate(data, method="nelder-mead", max_evaluations=4000 * 30)
    row("Nelder-Mead, sum of distances, 4000n", r_nm4.solve_seconds, r_nm4.evaluations,
        evaluate(r_nm4, held).fit.rms)
    print(f"speed-up of the analytic Jacobian over finite differences: {t_fd / t_lm:.1f}x")

    # offsets on a correct geometry: the encoders shifted, base known
    shift = np.zeros(gt.parameters.size)
    shift[gt.offset_parameter_indices] = rng.normal(0.0, 0.03, 7)
    drifted = gt.with_parameters(gt.parameters + shift)
    held_off = synthetic_dataset(drifted, drifted, q_held, T_m_b=T_gt)
    floor_off = cramer_rao_floor(synthetic_dataset(drifted, drifted, q, T_m_b=T_gt),
                                 held_off, SIGMA, "offsets")
    off_data = synthetic_dataset(drifted, gt, q, T_m_b=T_gt, sigma=SIGMA, rng=rng)
    t_off, r_off = median_seconds(lambda: calibrate(off_data, "offsets"), 50)
    print(f"\noffsets (daily) variant: solve {t_off * 1e3:.2f} ms (median), "
          f"{r_off.evaluations} evaluations; floor {floor_off * 1e3:.3f} mm (ANCHORS: 1.64)")

    sq_full, sq_off, t_full_mc = [], [], []
    for _ in range(N_DRAWS):
        d = synthetic_dataset(truth, nominal, q, T_m_b=T_MB, sigma=SIGMA, rng=rng,
                              prior=np.eye(4))
        r = calibrate(d)
        t_full_mc.append(r.solve_seconds)
        sq_full.append(evaluate(r, held).fit.rms ** 2)
        d = synthetic_dataset(drifted, gt, q, T_m_b=T_gt, sigma=SIGMA, rng=rng)
        sq_off.append(evaluate(calibrate(d, "offsets"), held_off).fit.rms ** 2)
    mc_full, mc_off = np.sqrt(np.mean(sq_full)), np.sqrt(np.mean(sq_off))
    print(f"\nMonte Carlo over {N_DRAWS} noise draws, held-out RMS against truth:")
    print(f"  full:    {mc_full * 1e3:.3f} mm = {mc_full / floor:.3f}x the floor "
          f"({floor * 1e3:.3f} mm); solve median {np.median(t_full_mc) * 1e3:.2f} ms")
    print(f"  offsets: {mc_off * 1e3:.3f} mm = {mc_off / floor_off:.3f}x the floor "
          f"({floor_off * 1e3:.3f} mm)")
    print(f"targets: full <= 10 ms ({t_lm * 1e3:.2f}), offsets <= 2 ms ({t_off * 1e3:.2f}), "
          f"floor ratio <= 1.05 ({mc_full / floor:.3f}, {mc_off / floor_off:.3f})")


if __name__ == "__main__":
    main()
