"""Hand-eye AX = XB / AX = ZB: accuracy against the Cramer-Rao floor and time, vs OpenCV.

20 poses, seeded; noise 0.5 deg / 1 mm on both the robot and the camera poses (rotation
right-multiplied, translation additive), redrawn 300 times on the same poses. The floor is
(J^T J)^-1 of the whitened refinement at the truth (`hand_eye_floor`); ratios are the RMS error
of X over the square root of the floor's trace (rotation, translation). A second scene has a
nearly exact robot (0.01 deg / 0.02 mm) and a noisy camera. Times: the default seed
(`park_martin`, numpy) and the whole call against cv2.calibrateHandEye PARK in the same run.
Run: .venv/bin/python bench/bench_handeye.py
"""

from __future__ import annotations

import time

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.solve.handeye import (
    HAND_EYE_METHODS,
    ROBOT_WORLD_METHODS,
    calibrate_hand_eye,
    calibrate_robot_world_hand_eye,
    hand_eye_floor,
)
from calbench.solve.handeye_closed_form import park_martin

X_TRUE = from_rotvec_t([0.3, -0.5, 1.2], [0.05, -0.03, 0.10])
Z_TRUE = from_rotvec_t([0.1, 0.2, -0.3], [0.6, 0.1, 0.2])
DRAWS = 300


def perturb(T, sr, st, rng):
    out = T.copy()
    out[:, :3, :3] = T[:, :3, :3] @ Rotation.from_rotvec(rng.normal(0, sr, (len(T), 3))).as_matrix()
    out[:, :3, 3] += rng.normal(0, st, (len(T), 3))
    return out


def err(X):
    return rotation_angle(X[:3, :3] @ X_TRUE[:3, :3].T), np.linalg.norm(X[:3, 3] - X_TRUE[:3, 3])


def interleaved_ms(fns: dict, rounds: int = 300) -> dict:
    """Median time (ms) of each function, called in turn each round so load hits all alike."""
    times: dict[str, list] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: 1e3 * float(np.median(v)) for k, v in times.items()}


def scene(name, sigma, rng):
    sra, sta, srb, stb = sigma
    H = from_rotvec_t(rng.normal(0, 0.6, (20, 3)), rng.uniform(-0.3, 0.3, (20, 3)) + [0.3, 0, 0.5])
    B = invert(X_TRUE) @ invert(H) @ Z_TRUE
    floor = hand_eye_floor(H, B, X_TRUE, Z_TRUE, sigma)
    f = np.sqrt([np.trace(floor[:3, :3]), np.trace(floor[3:6, 3:6])])
    errors: dict[str, list] = {}
    reported: list = []
    kw = {"sigma_rot": (sra, srb), "sigma_trans": (sta, stb)}
    for _ in range(DRAWS):
        Hn, Bn = perturb(H, sra, sta, rng), perturb(B, srb, stb, rng)
        res = calibrate_hand_eye(Hn, Bn, **kw)
        errors.setdefault("refined (PARK_NUMPY seed)", []).append(err(res.X))
        est = calibrate_hand_eye(Hn, Bn)
        errors.setdefault("refined, noise estimated", []).append(err(est.X))
        reported.append(np.sqrt(3) * np.array(est.std_X))
        errors.setdefault("numpy PARK_NUMPY", []).append(err(res.X_closed_form))
        for m in HAND_EYE_METHODS:
            X0 = calibrate_hand_eye(Hn, Bn, method=m, refine=False, **kw).X
            errors.setdefault(f"cv2 {m}", []).append(err(X0))
        rw = calibrate_robot_world_hand_eye(Hn, Bn, **kw)
        errors.setdefault("refined (SHAH seed)", []).append(err(rw.X))
        for m in ROBOT_WORLD_METHODS:
            X0 = rw.X_closed_form if m == "SHAH" else calibrate_robot_world_hand_eye(
                Hn, Bn, method=m, refine=False, **kw).X
            errors.setdefault(f"cv2 RW {m}", []).append(err(X0))
    print(f"\n## {name}: floor {np.degrees(f[0]):.3f} deg, {f[1] * 1e3:.3f} mm "
          f"({DRAWS} draws)")
    print(f"{'method':26s} {'rot/floor':>10s} {'trans/floor':>12s}")
    for k, e in errors.items():
        rms = np.sqrt(np.mean(np.square(e), axis=0))
        print(f"{k:26s} {rms[0] / f[0]:10.3f} {rms[1] / f[1]:12.3f}")
    rms = np.sqrt(np.mean(np.square(errors["refined, noise estimated"]), axis=0))
    spread = rms / np.sqrt(np.mean(np.square(reported), axis=0))
    print(f"noise estimated: RMS error / RMS reported std {spread[0]:.3f} (rot), "
          f"{spread[1]:.3f} (trans)")
    return H, B, Hn, Bn, kw


def main() -> None:
    rng = np.random.default_rng(0)
    s = (np.radians(0.5), 1e-3, np.radians(0.5), 1e-3)
    H, B, Hn, Bn, kw = scene("both noisy (0.5 deg / 1 mm each)", s, rng)
    scene("camera noisy, robot nearly exact", (np.radians(0.01), 2e-5, s[2], s[3]), rng)

    A, B = Hn, Bn
    t = interleaved_ms({
        "park": lambda: cv2.calibrateHandEye(
            A[:, :3, :3], A[:, :3, 3], B[:, :3, :3], B[:, :3, 3],
            method=cv2.CALIB_HAND_EYE_PARK),
        "numpy": lambda: park_martin(A, B),
        "closed": lambda: calibrate_hand_eye(Hn, Bn, refine=False, **kw),
        "full": lambda: calibrate_hand_eye(Hn, Bn, **kw),
        "cv2 seed": lambda: calibrate_hand_eye(Hn, Bn, method="PARK", **kw),
        "est": lambda: calibrate_hand_eye(Hn, Bn),
    })
    park = t["park"]
    print("\n## time (median of 300 interleaved calls, 20 pairs; ratio to cv2 PARK alone)")
    rows = [
        ("cv2.calibrateHandEye PARK alone", "park"),
        ("park_martin (numpy) alone", "numpy"),
        ("calibrate_hand_eye, closed form only", "closed"),
        ("calibrate_hand_eye, refined", "full"),
        ("calibrate_hand_eye, refined, cv2 PARK seed", "cv2 seed"),
        ("calibrate_hand_eye, noise estimated", "est"),
    ]
    for label, k in rows:
        print(f"{label:44s} {t[k]:7.3f} ms  ({t[k] / park:.2f}x)")
    print(f"{'  of which the refinement':44s} {t['full'] - t['closed']:7.3f} ms  "
          f"({(t['full'] - t['closed']) / park:.2f}x)")

if __name__ == "__main__":
    main()
