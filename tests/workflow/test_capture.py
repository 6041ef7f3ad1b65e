"""The kinematic step's designed marker dots: as many as the shuffled grid's, each once, each
reached by the nominal arm, and predicting a smaller held-out error than the grid."""

from __future__ import annotations

import numpy as np

from calbench.geometry.se3 import transform_points
from calbench.hardware.sim import build_modules
from calbench.io.robot_format import robot_to_dict
from calbench.solve.design import design_model, heldout_rms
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
