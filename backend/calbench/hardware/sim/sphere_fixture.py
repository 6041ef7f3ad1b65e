"""The sphere fixture in the hand seen by the stereo rig on the neck (seed 001), as a simulated
module observes it.

`observe_sphere` drives the arm to random configurations where the rig sees the fixture, aims
the head at it with the neck's leading joints and measures its centre in the eye frame e with
the noise of a stereo centre found to `sphere_px_std` px: sigma_x = sigma_y = z s / f,
sigma_z = z^2 s sqrt(2) / (f B) (seed 002 Eq. 1, differentiated). `sphere_view` gives the
rig's depth map of the fixture for the Hough finder.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import compose, invert, transform_points
from calbench.hardware.sim.spec import KinematicSamples
from calbench.hardware.sim.sphere import DepthMapSettings, sphere_depth_map
from calbench.solve.kinematic_model import KinematicDataset
from calbench.vision.camera import project_points

if TYPE_CHECKING:  # the module holds the arm, neck and rig; the fixture only drives them
    from calbench.hardware.sim.module import SimModule


def _measure(module: SimModule, rng: np.random.Generator, mid, half):
    """One configuration: (arm readings, neck readings, measured and true centre in e) or
    None when the rig does not see the fixture there."""
    arm, neck, spec = module.arm, module.neck, module.spec
    assert neck is not None and spec.neck is not None
    arm.move_to(rng.uniform(mid - half, mid + half))
    p_b = arm.tool_point_base()
    neck.move_to(_aim_neck(module, p_b))
    p_e = transform_points(invert(module.T_b_e()), p_b[None, :])[0]
    p_r = transform_points(invert(spec.neck.T_e_r), p_e[None, :])[0]
    if not _sphere_visible(module, p_r):
        return None
    rig = spec.rig
    f, s = rig.right.fx, spec.sphere_px_std
    baseline = float(np.linalg.norm(rig.T_r_l[:3, 3]))
    z = p_r[2]
    sigma = np.array([z * s / f, z * s / f, z * z * s * np.sqrt(2) / (f * baseline)])
    noise = rng.normal(0.0, 1.0, 3) * sigma
    measured = transform_points(spec.neck.T_e_r, (p_r + noise)[None, :])[0]
    return arm.read_joints(), neck.read_joints(), measured, p_e


def observe_sphere(module: SimModule, n: int, rng: np.random.Generator) -> KinematicSamples:
    """`n` samples of the fixture's centre in the eye frame (module docstring), drawn within
    `sample_fraction` of the arm's limits; DegenerateDataError when the rig sees it in fewer
    than n of 60 n configurations."""
    return gather_sphere_samples(module, n, rng, _measure, "the rig saw")


Measure = Callable[..., "tuple[NDArray[np.float64], ...] | None"]


def gather_sphere_samples(
    module: SimModule, n: int, rng: np.random.Generator, measure: Measure, found_by: str
) -> KinematicSamples:
    """Drive the arm to up to 60 n random configurations within `sample_fraction` of its
    limits and keep the first `n` that `measure(module, rng, mid, half)` measures (arm
    readings, neck readings, measured and true centre in e), as a closed-loop data set;
    DegenerateDataError, saying what `found_by` it, when fewer are found."""
    if module.neck is None or module.spec.neck is None:
        raise InvalidInputError(f"{module.module_id} has no camera on a neck")
    if n < 1:
        raise InvalidInputError(f"ask for at least one sphere sample, not {n}")
    arm, neck, spec = module.arm, module.neck, module.spec
    mid, half = (arm.lower + arm.upper) / 2, (arm.upper - arm.lower) / 2 * spec.sample_fraction
    samples = []
    for _ in range(60 * n):
        if len(samples) == n:
            break
        got = measure(module, rng, mid, half)
        if got is not None:
            samples.append(got)
    if len(samples) < n:
        raise DegenerateDataError(
            f"{module.module_id}: {found_by} the sphere fixture in only {len(samples)} of the "
            f"{n} configurations asked for"
        )
    arm.home()
    neck.home()
    joints, cams, measured, true = (np.array(c) for c in zip(*samples, strict=True))
    dataset = KinematicDataset(
        robot=spec.nominal,
        joints=joints,
        points=measured,
        ids=tuple(f"c{i:03d}" for i in range(n)),
        camera_chain=spec.neck.nominal,
        camera_joints=cams,
        measurement_frame="camera",
    )
    return KinematicSamples(dataset=dataset, true_points=true)


def _aim_neck(module: SimModule, p_b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Neck readings that put the point p_b (base frame) on the right camera's axis, as far
    as the neck limits allow."""
    assert module.neck is not None and module.spec.neck is not None
    neck, T_e_r, k = module.neck, module.spec.neck.T_e_r, module.spec.neck.n_aiming
    q_phys = neck.q_physical
    lo, hi = neck.lower + neck.encoder_offsets, neck.upper + neck.encoder_offsets

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        q = q_phys.copy()
        q[:k] = x
        T_b_r = compose(neck.true_geometry.link_transforms(q[None, :])[0], T_e_r)
        p = transform_points(invert(T_b_r), p_b[None, :])[0]
        return p[:2] / max(np.linalg.norm(p), 1e-9)

    x0 = np.clip(q_phys[:k], lo[:k] + 1e-9, hi[:k] - 1e-9)
    fit = least_squares(residual, x0, bounds=(lo[:k], hi[:k]))
    q = q_phys.copy()
    q[:k] = fit.x
    return np.clip(q - neck.encoder_offsets, neck.lower, neck.upper)


def _sphere_visible(module: SimModule, p_r: NDArray[np.float64]) -> bool:
    """Whether the sphere centre p_r (right camera frame) is 0.3-1.5 m ahead and its image
    lies inside both cameras' images."""
    if not 0.3 <= p_r[2] <= 1.5:
        return False
    rig = module.spec.rig
    p_l = transform_points(invert(rig.T_r_l), p_r[None, :])
    for camera, p in ((rig.right, p_r[None, :]), (rig.left, p_l)):
        uv = project_points(camera, p)[0]
        w, h = camera.image_size
        r_px = camera.fx * module.spec.sphere_radius / p[0, 2]
        if not (r_px <= uv[0] <= w - 1 - r_px and r_px <= uv[1] <= h - 1 - r_px):
            return False
    return True


def sphere_view(
    module: SimModule, rng: np.random.Generator, settings: DepthMapSettings | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The rig's depth map (H, W) of the sphere fixture now, and the true centre (3,) m in
    the right camera frame."""
    spec = module.spec
    p_w = transform_points(invert(spec.T_b_w), module.arm.tool_point_base()[None, :])
    centre_r = transform_points(invert(module.rig.T_w_r()), p_w)[0]
    if settings is None:
        settings = DepthMapSettings(baseline=float(np.linalg.norm(spec.rig.T_r_l[:3, 3])))
    return sphere_depth_map(spec.rig.right, centre_r, spec.sphere_radius, rng, settings), centre_r
