"""The kinematic step's designed marker dots: as many at each plate height as the shuffled
grid's, each once, each reached by the nominal arm, and predicting a smaller held-out error
than the grid (measured: 0.76x)."""

from __future__ import annotations

import numpy as np

from calbench.geometry.se3 import invert, transform_points
from calbench.hardware.sim import build_modules
from calbench.io.robot_format import robot_to_dict
from calbench.solve.design import design_model, heldout_rms
from calbench.solve.identifiability import places_tool
from calbench.solve.kinematic import calibrate
from calbench.solve.kinematic_model import synthetic_dataset
from calbench.vision.targets import DotGrid
from calbench.workflow.capture import designed_dot_targets, dot_aims_w, dot_targets
from calbench.workflow.procedures import FULL
from calbench.workflow.rig import ModuleRig, PlateInfo


def _rig() -> ModuleRig:
    spec = build_modules("kiwifruit", 0)["m1"].spec
    return ModuleRig(module_id="m1", robot=None, camera=None,  # type: ignore[arg-type]
                     nominal=robot_to_dict(spec.nominal), T_b_w_nominal=spec.T_b_w_nominal,
                     plate=PlateInfo(spec.T_w_ref, spec.h_ref, tuple(spec.plate_heights)))


def _reached(rig: ModuleRig, targets: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """The nominal arm's joints (N, n) at each target and whether it reaches it (N,)."""
    aims_b = np.vstack([transform_points(rig.T_b_w_nominal, dot_aims_w(
        rig.plate.T_w_g(t["height"]), np.array(t["xy_g"]))) for t in targets])
    ik = rig.nominal_model().inverse_kinematics(aims_b)
    return ik.q, ik.success


def test_designed_dots_are_reached_and_predict_below_the_shuffled_grid() -> None:
    rig = _rig()
    spec = next(s for s in FULL.steps if s.name == "kinematic")
    designed = designed_dot_targets(spec, rig)
    n = len(designed)
    assert n == spec.views * len(rig.plate.heights)
    assert all(sum(t["height"] == h for t in designed) == spec.views for h in rig.plate.heights)
    assert len({(t["height"], t["dot"]) for t in designed}) == n
    xy = DotGrid().object_points()[:, :2]
    assert all(np.allclose(t["xy_g"], xy[t["dot"]]) for t in designed)
    grids = [dot_targets(spec, rig.plate.heights, seed) for seed in range(15)]
    # judged over every dot the grids and the design use (the plate's workspace); a grid's
    # dots the arm cannot reach are skipped when marking, so they bring nothing
    q, ok = _reached(rig, designed + [t for g in grids for t in g])
    assert ok[:n].all()
    model = design_model(rig.nominal_model(), q[ok], "full")
    row = np.cumsum(ok) - 1
    grid_rms = [heldout_rms(model, row[n * (k + 1):n * (k + 2)][ok[n * (k + 1):n * (k + 2)]],
                            0.001) for k in range(len(grids))]
    assert heldout_rms(model, np.arange(n), 0.001) < 0.9 * np.median(grid_rms)


def test_designed_dots_calibrate_the_arm_better_than_the_shuffled_grid() -> None:
    """Calibrating (not only predicting): 20 noise draws of 0.1 mm per axis, the held-out
    error over 300 configurations in the middle half of the joint ranges. Measured: median
    0.048 mm designed against 0.065 mm for a fresh shuffled grid per draw (0.74x); one draw's
    RMS has a relative spread near 0.2 (14 parameters), the median of 20 about 0.05, so the
    bound 0.9 is two of the ratio's spread above what was measured."""
    spec = build_modules("kiwifruit", 0)["m1"].spec
    rig = _rig()
    step = next(s for s in FULL.steps if s.name == "kinematic")
    T_true, prior = invert(spec.T_b_w), invert(spec.T_b_w_nominal)
    lo, hi = spec.nominal.lower, spec.nominal.upper
    held = np.random.default_rng(0).uniform(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo),
                                            (300, 3))
    held = held[[places_tool(spec.true_geometry, q[None]) for q in held]]

    def heldout(targets: list[dict], rng: np.random.Generator) -> float:
        q, ok = _reached(rig, targets)
        ds = synthetic_dataset(spec.true_geometry, spec.nominal, q[ok], T_m_b=T_true,
                               sigma=1e-4, rng=rng, prior=prior)
        result = calibrate(ds, "full")
        h = held[[places_tool(result.robot, q[None]) for q in held]]
        d = (transform_points(result.T_m_b, result.robot.tool_points(h))
             - transform_points(T_true, spec.true_geometry.tool_points(h)))
        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))

    designed = designed_dot_targets(step, rig)
    errors: tuple[list[float], list[float]] = ([], [])
    for s in range(20):
        rng = np.random.default_rng([s, 5])
        errors[0].append(heldout(designed, rng))
        errors[1].append(heldout(dot_targets(step, rig.plate.heights, 1000 + s), rng))
    assert np.median(errors[0]) < 0.9 * np.median(errors[1])
