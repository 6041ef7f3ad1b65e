"""What the 3D view adds for the hand-eye sessions and the lab test (api/viewer.py's follow loop
calls `draw_extras` every FOLLOW_S): for a module with a camera on a neck, the right camera's
frame where the neck holds it now (the newest hand-eye session's updated neck, else its as-built
one) and the newest logged sample's ball, measured (red) and predicted as built (blue) and
updated (green); for a module after a lab test, its fruit where they truly are, green when
reached within the threshold, red when reached beyond it, grey when not driven to. Names sit
under the module's layer, `/modules/<id>/handeye/...` and `/modules/<id>/labtest/fruit`."""

from __future__ import annotations

from typing import Any

import numpy as np

from calbench.errors import CalbenchError
from calbench.geometry.se3 import compose, transform_points
from calbench.hardware.protocols import SphereFixture
from calbench.io.robot_format import robot_from_dict
from calbench.store import modules as module_repo
from calbench.store import sessions as session_repo
from calbench.viz.scene import module_root, pose_of
from calbench.workflow import handeye_gather as gather
from calbench.workflow.labtest import PICK
from calbench.workflow.labtest_run import THRESHOLD_M

RED, BLUE, GREEN, GREY = (220, 30, 30), (40, 60, 230), (30, 180, 60), (150, 150, 150)


def draw_extras(viewer: Any) -> None:
    """Draw (or move) the extras of every module the viewer's server holds."""
    scene = viewer.server.scene
    for module_id, rig in viewer.state.rigs.items():
        with viewer.state.db() as db:
            try:
                if isinstance(rig.fixture, SphereFixture):
                    _head(scene, db, module_id, rig.fixture)
                _fruit(scene, db, module_id)
            except CalbenchError:  # a session that cannot be drawn (yet) leaves the rest drawn
                continue


def _newest(db, module_id: str, kinds: tuple[str, ...]):
    return next((s for s in session_repo.list_sessions(db, module_id=module_id, limit=20)
                 if s.kind in kinds), None)


def _head(scene, db, module_id: str, fixture: SphereFixture) -> None:
    cal = _newest(db, module_id, ("handeye-full", "handeye-daily"))
    module = module_repo.get_module(db, module_id=module_id)
    if cal is None or cal.id is None or module is None:
        return
    before = gather.as_built(db, cal, module.hardware)
    after = gather.updated(db, cal)
    models = after or before
    neck = robot_from_dict(models.camera_chain)
    c = fixture.neck.read_joints()
    T_w_r = compose(neck.link_transforms(c[None, :])[0], models.T_e_r)  # world = the chest
    wxyz, t = pose_of(T_w_r)
    root = f"{module_root(module_id)}/handeye"
    scene.add_frame(f"{root}/camera", wxyz=wxyz, position=t, axes_length=0.06,
                    axes_radius=0.003)
    kept = [s for s in session_repo.list_captures(db, session_id=cal.id, step_name=gather.GATHER,
                                                  include_dropped=False) if "centre_r" in s.meta]
    if not kept:
        return
    last = kept[-1]
    q, cn = np.asarray(last.joints), np.asarray(last.meta["neck"])
    T_w_r_then = compose(neck.link_transforms(cn[None, :])[0], models.T_e_r)
    points = [transform_points(T_w_r_then, np.asarray(last.meta["centre_r"])[None, :])[0],
              transform_points(T_w_r_then, before.predict_r(q, cn))[0]]
    colours = [RED, BLUE]
    if after is not None:
        points.append(transform_points(T_w_r_then, after.predict_r(q, cn))[0])
        colours.append(GREEN)
    scene.add_point_cloud(f"{root}/ball", np.array(points, np.float32),
                          np.array(colours, np.uint8), point_size=0.02, point_shape="circle")


def _fruit(scene, db, module_id: str) -> None:
    cal = _newest(db, module_id, ("labtest",))
    if cal is None or cal.id is None:
        return
    module = module_repo.get_module(db, module_id=module_id)
    limit = THRESHOLD_M if module is None else float(
        module.hardware.get("labtest", {}).get("threshold_m", THRESHOLD_M))
    by_fruit: dict[int, tuple[list[float], tuple[int, int, int]]] = {}
    for c in session_repo.list_captures(db, session_id=cal.id, step_name=PICK,
                                        include_dropped=False):
        m = c.meta
        if m.get("true_w") is None:
            continue
        colour = GREY if not m.get("driven") else (
            GREEN if m.get("error_m") is not None and m["error_m"] <= limit else RED)
        if by_fruit.get(m["fruit"], (None, GREEN))[1] != RED:  # a miss in any run shows
            by_fruit[int(m["fruit"])] = (m["true_w"], colour)
    if by_fruit:
        pts = np.array([p for p, _ in by_fruit.values()], np.float32)
        cols = np.array([col for _, col in by_fruit.values()], np.uint8)
        scene.add_point_cloud(f"{module_root(module_id)}/labtest/fruit", pts, cols,
                              point_size=0.06, point_shape="circle")
