"""The sphere fixture rendered in the rig's images and found by the module's chain (images ->
depth map -> sphere finder), and that chain end to end into the closed-loop calibration."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.hardware.sim import build_modules
from calbench.hardware.sim.sphere_render import locate_sphere, render_sphere_pair
from calbench.solve.kinematic import ParameterMask, calibrate, evaluate
from calbench.solve.kinematic_model import KinematicDataset

SIGMA_D = 0.25  # px: the disparity precision of block matching (the module's sphere_px_std)


def _module():
    return build_modules("robonaut", 0, speed_factor=1e6)["m1"]


@pytest.mark.parametrize("centre", [(-0.03, -0.02, 0.6), (0.0, 0.0, 0.8), (0.03, 0.02, 1.0)])
def test_the_chain_finds_the_rendered_fixture_within_one_pixels_depth_precision(centre) -> None:
    """Thousands of depths on the sphere: its centre comes out better than one pixel's depth,
    sigma_z = z^2 sigma_d / (f B) (1.8-4.9 mm here), though not to the finder's own std
    (tens of um): SGBM's errors are correlated between neighbouring pixels (about 1 mm, most
    along the depth)."""
    module = _module()
    rig, radius = module.spec.rig, module.spec.sphere_radius
    c = np.array(centre)
    left, right = render_sphere_pair(rig, c, radius, np.random.default_rng(1))
    assert left.shape == right.shape == (480, 640)
    det = locate_sphere(rig, left, right, c + [0.012, -0.01, 0.015], radius)
    assert det.found and det.centre is not None, det.reason
    sigma_z = c[2] ** 2 * SIGMA_D / (rig.right.fx * np.linalg.norm(rig.T_r_l[:3, 3]))
    assert np.linalg.norm(det.centre - c) < sigma_z
    assert det.n_inliers > 500


def test_a_sphere_behind_the_rig_is_refused() -> None:
    rig = _module().spec.rig
    with pytest.raises(InvalidInputError, match="before the rig"):
        render_sphere_pair(rig, [0.0, 0.0, -0.5], 0.035, np.random.default_rng(0))


@pytest.mark.slow  # about 1 s a sample: two SGBM runs of the 640 x 480 pair and the finder
def test_daily_closed_loop_calibration_from_rendered_images_removes_the_power_cycle() -> None:
    """Images -> depth -> sphere -> closed loop: after a power cycle, 8 samples found in
    rendered images give back the 7 arm and 2 neck encoder shifts within 4 of their std (the
    std from the residuals, so from the chain's real errors), and the prediction of the true
    centres drops from centimetres to the chain's few millimetres."""
    module = _module()
    before = module.truth()
    old = np.concatenate([module.arm.encoder_offsets, module.neck.encoder_offsets])
    shift = module.power_cycle() - old
    samples = module.observe_sphere_rendered(8, np.random.default_rng(3))
    d = samples.dataset
    chain_error = np.linalg.norm(d.points - samples.true_points, axis=1)
    assert np.all(chain_error < 0.01) and d.measurement_frame == "camera"

    def on(points, robot, chain) -> KinematicDataset:
        return KinematicDataset(robot=robot, joints=d.joints, points=points, camera_chain=chain,
                                camera_joints=d.camera_joints, measurement_frame="camera")

    names = [f"joints[{i}].theta_offset" for i in range(7)]
    names += [f"camera_chain.joints[{i}].theta_offset" for i in range(2)]  # the third is fixed
    result = calibrate(on(d.points, before.robot, before.camera_chain), ParameterMask(tuple(names)))
    est = {p.name: p for p in result.parameters}
    for name, delta in zip(names, shift[:9], strict=True):
        assert abs(est[name].estimate - est[name].nominal - delta) < 4 * est[name].std, name
    truth_before = evaluate(before.robot,
                            on(samples.true_points, before.robot, before.camera_chain))
    truth_after = evaluate(result, on(samples.true_points, result.robot, result.camera_chain))
    assert truth_before.fit.rms > 0.02
    # 24 equations, 9 parameters: the fit leaves about the chain's error, a few mm
    assert truth_after.fit.rms < 2 * np.sqrt(np.mean(chain_error**2))
