"""point_base_std (solve/uncertainty.py) against the Monte Carlo spread of the points reached.

For each arm: a kinematic calibration (30 D-optimal configurations, 0.5 mm noise per axis,
every identifiable parameter and the base pose free) and T_b_w from a rigid fit of 70 board
dots (0.5 mm), repeated over noise draws. Each draw transforms 20 world points across the
workspace with transform_points_with_std (T_b_w's covariance and the arm's), drives the true
arm to the joints the calibrated model's inverse kinematics gives, and records where the tool
lands against the true point. Ratio = spread (std over draws, per point and axis) / the
reported std (RMS over draws); 1.0 is honest, the target 0.8-1.25 everywhere.
The baseline: the same ratio for the T_b_w term alone (ignoring the arm), which is what a
transform endpoint that propagates only the rigid fit would report.
Run: .venv/bin/python bench/bench_uncertainty.py [draws]
"""

from __future__ import annotations

import sys
import time

import numpy as np

from calbench.geometry.rigid import fit_rigid
from calbench.geometry.se3 import from_rotvec_t, invert, transform_points
from calbench.hardware.sim import build_modules
from calbench.robot.presets import robonaut_arm_nominal, robonaut_arm_truth
from calbench.solve.design import design_configurations, design_model, uniform_configurations
from calbench.solve.kinematic import calibrate
from calbench.solve.kinematic_model import synthetic_dataset
from calbench.solve.uncertainty import arm_uncertainty, transform_points_with_std

SIGMA = 5e-4
T_M = from_rotvec_t([0.02, -0.01, 0.03], [0.1, -0.2, 0.3])


def monte_carlo(name: str, truth, nominal, T_b_w_true, draws: int) -> None:
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    q_cal = design_configurations(design_model(nominal, uniform_configurations(
        nominal, 1500, rng)), 30, criterion="D").joints
    exact = synthetic_dataset(truth, nominal, q_cal, T_m_b=T_M, prior=T_M)
    G = invert(calibrate(exact, "full").T_m_b) @ T_M  # the calibrated base gauge
    T_bw = G @ T_b_w_true
    q_test = uniform_configurations(truth, 20, rng)
    q_test = 0.9 * q_test + 0.05 * (truth.lower + truth.upper)
    p_w = transform_points(invert(T_b_w_true), truth.tool_points(q_test))
    c = transform_points(T_b_w_true, p_w).mean(axis=0)
    grid = np.stack(np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(-0.2, 0.2, 5),
                                [0.0, 0.1]), -1).reshape(-1, 3) + transform_points(
        invert(T_b_w_true), c[None])[0]
    errors, full, rigid_only, skipped = [], [], [], 0
    for _ in range(draws):
        ds = synthetic_dataset(truth, nominal, q_cal, T_m_b=T_M, sigma=SIGMA,
                               rng=rng, prior=T_M)
        res = calibrate(ds, "full")
        fit = fit_rigid(grid, transform_points(T_bw, grid) + rng.normal(0, SIGMA, grid.shape))
        out = transform_points_with_std(p_w, fit.T_dst_src, fit.cov,
                                        arm=arm_uncertainty(res, ds), q0=q_test)
        if not out.reachable.all():
            skipped += 1
            continue
        errors.append(transform_points(G, truth.tool_points(out.joints))
                      - transform_points(T_bw, p_w))
        full.append(out.std_b)
        rigid_only.append(transform_points_with_std(p_w, fit.T_dst_src, fit.cov).std_b)
    spread = np.std(errors, axis=0)
    print(f"{name}: {len(errors)} draws ({skipped} with an unreachable point skipped), reported "
          f"std {np.mean(full) * 1e3:.3f} mm on average, {time.perf_counter() - t0:.0f} s")
    for label, stds in (("T_b_w and arm", full), ("T_b_w only (baseline)", rigid_only)):
        r = spread / np.sqrt(np.mean(np.square(stds), axis=0))
        print(f"  {label:22s} spread / reported std: min {r.min():.3f}  median "
              f"{np.median(r):.3f}  max {r.max():.3f}  (60 point-axes)")


def main() -> None:
    draws = int(sys.argv[1]) if len(sys.argv) > 1 else 300
    spec = build_modules("kiwifruit", 0)["m1"].spec
    monte_carlo("kiwifruit (simulated module m1)", spec.true_geometry, spec.nominal,
                spec.T_b_w, draws)
    monte_carlo("Robonaut (seed 001 tables)", robonaut_arm_truth(), robonaut_arm_nominal(),
                from_rotvec_t([0.1, 0.2, -0.3], [0.4, 0.1, -0.2]), draws)


if __name__ == "__main__":
    main()
