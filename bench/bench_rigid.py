"""World-to-base rigid fit: fit_rigid (SVD) vs the seed's linear 12-parameter fit vs OpenCV.

The 13x17 dot grid at 50 mm (seed 000), 0.5 mm isotropic noise on the base-frame points,
500 seeded draws. Scenes: one plate height (planar) and three heights 100 mm apart. The floor
is the rigid fit's sigma^2 (J^T J)^-1 at the truth (rotation: trace of its 3x3 block; the
translation is compared at the points' centroid, where the fits agree best). Ratios are RMS
errors over the floor; cv2.estimateAffine3D's 3x4 matrix and the linear fit's are projected
to the nearest rotation. fit_rigid forms its covariance on first access to `.cov`: timed
alone and with that access. Run: .venv/bin/python bench/bench_rigid.py
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from calbench.errors import DegenerateDataError
from calbench.geometry.rigid import fit_affine_linear, fit_rigid
from calbench.geometry.se3 import from_rotvec_t, rotation_angle, transform_points
from calbench.vision.targets import DotGrid

T_TRUE = from_rotvec_t([0.1, -0.2, 0.3], [0.4, -0.1, 0.8])
SIGMA = 0.5e-3
DRAWS = 500


def nearest_rotation(M):
    U, _, Vt = np.linalg.svd(M)
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def errors(M, t, centroid):
    """Rotation error (rad) of the nearest rotation to M, and the error at the centroid (m)."""
    rot = rotation_angle(nearest_rotation(M) @ T_TRUE[:3, :3].T)
    at_c = M @ centroid + t - transform_points(T_TRUE, centroid[None])[0]
    return rot, np.linalg.norm(at_c)


def cv2_affine(P, Q):
    _, out, _ = cv2.estimateAffine3D(P, Q)
    return out[:, :3], out[:, 3]


def median_us(f, n=2000):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ts))


def scene(name, heights, rng):
    P = np.vstack([DotGrid().object_points() + [0, 0, h] for h in heights])
    c = P.mean(axis=0)
    exact = fit_rigid(P, transform_points(T_TRUE, P) + 1e-9 * rng.normal(size=P.shape))
    floor = exact.cov * SIGMA**2 / (np.sum(exact.residuals**2) / (3 * len(P) - 6))
    # the floor's translation at the centroid: sigma / sqrt(N) per axis
    f_rot, f_t = np.sqrt(np.trace(floor[:3, :3])), SIGMA * np.sqrt(3 / len(P))
    errs: dict[str, list] = {"fit_rigid": [], "linear (Eq. 17)": [], "cv2.estimateAffine3D": []}
    linear_note = None
    for _ in range(DRAWS):
        Q = transform_points(T_TRUE, P) + rng.normal(0, SIGMA, P.shape)
        r = fit_rigid(P, Q)
        errs["fit_rigid"].append(errors(r.T_dst_src[:3, :3], r.T_dst_src[:3, 3], c))
        try:
            lin = fit_affine_linear(P, Q)
            errs["linear (Eq. 17)"].append(errors(lin.T_dst_src[:3, :3], lin.T_dst_src[:3, 3], c))
        except DegenerateDataError as exc:
            linear_note = str(exc)
        errs["cv2.estimateAffine3D"].append(errors(*cv2_affine(P, Q), c))
    print(f"\n## {name}: {len(P)} points, floor {np.degrees(f_rot) * 1e3:.1f} mdeg, "
          f"{f_t * 1e3:.3f} mm at the centroid ({DRAWS} draws)")
    for k, e in errs.items():
        if not e:
            print(f"{k:22s} refused: {linear_note}")
            continue
        rms = np.sqrt(np.mean(np.square(e), axis=0))
        print(f"{k:22s} rot {rms[0] / f_rot:6.2f}x  centroid {rms[1] / f_t:6.2f}x")
    t_r = median_us(lambda: fit_rigid(P, Q))
    t_rc = median_us(lambda: fit_rigid(P, Q).cov)
    t_cv = median_us(lambda: cv2_affine(P, Q))
    line = (f"time: fit_rigid {t_r:.0f} us (with .cov {t_rc:.0f} us), "
            f"cv2.estimateAffine3D {t_cv:.0f} us ({t_cv / t_r:.2f}x)")
    if linear_note is None:
        t_l = median_us(lambda: fit_affine_linear(P, Q))
        line += f", linear {t_l:.0f} us ({t_l / t_r:.2f}x)"
    print(line)


def main() -> None:
    rng = np.random.default_rng(0)
    scene("one plate height", (0.0,), rng)
    scene("three plate heights (0, 100, 200 mm)", (0.0, 0.1, 0.2), rng)


if __name__ == "__main__":
    main()
