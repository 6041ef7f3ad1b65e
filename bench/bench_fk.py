"""Forward kinematics of a 7-DOF DH chain in batches of 10k configurations.

Compares calbench's DHChain (structure of arrays: one small matrix product per twist, joint
rotations as complex turns) against a naive batched 4x4 chain (build A_i (N, 4, 4) per joint,
multiply) in the same process. Prints microseconds per configuration and the ratio.

Run: .venv/bin/python bench/bench_fk.py
"""

from __future__ import annotations

import time

import numpy as np

from calbench.robot.presets import robonaut_arm_nominal

BATCH = 10_000
REPEATS = 30


def naive_forward(chain, q: np.ndarray) -> np.ndarray:
    """T_b_n (N, 4, 4) by batched 4x4 products A_1 ... A_n (modified convention)."""
    n = q.shape[0]
    out = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for j, qi in zip(chain.joints, q.T, strict=True):
        th = qi + j.theta_offset
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(j.alpha), np.sin(j.alpha)
        a = np.zeros((n, 4, 4))
        a[:, 0, 0], a[:, 0, 1], a[:, 0, 3] = ct, -st, j.a
        a[:, 1, 0], a[:, 1, 1], a[:, 1, 2], a[:, 1, 3] = st * ca, ct * ca, -sa, -sa * j.d
        a[:, 2, 0], a[:, 2, 1], a[:, 2, 2], a[:, 2, 3] = st * sa, ct * sa, ca, ca * j.d
        a[:, 3, 3] = 1.0
        out = out @ a
    return out


def median_us(fn, q: np.ndarray) -> float:
    fn(q)
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn(q)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) / len(q) * 1e6


def main() -> None:
    chain = robonaut_arm_nominal()
    q = np.random.default_rng(0).uniform(chain.lower, chain.upper, size=(BATCH, 7))
    err = np.abs(chain.link_transforms(q) - naive_forward(chain, q)).max()
    naive = median_us(lambda x: naive_forward(chain, x), q)
    pose = median_us(chain.link_transforms, q)
    point = median_us(chain.tool_points, q)
    jac = median_us(chain.tool_jacobian_parameters, q)
    print(f"7-DOF FK, batches of {BATCH}, median of {REPEATS} (max |difference| {err:.1e})")
    print(f"  naive batched 4x4 chain         {naive:6.3f} us/config   (baseline)")
    for label, t in (("DHChain.link_transforms (T_b_n)", pose), ("DHChain.tool_points", point)):
        print(f"  {label:<31} {t:6.3f} us/config   {naive / t:4.1f}x faster")
    print(f"  tool_jacobian_parameters        {jac:6.3f} us/config   (N, 3, 31)")


if __name__ == "__main__":
    main()
