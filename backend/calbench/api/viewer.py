"""The 3D view: a viser server on its own port showing the harvester's modules in their shared
world frame (frames, camera frustums, the arm's links), from each module's published
calibration, or its nominal geometry before the first one."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import viser

from calbench.api.state import AppState
from calbench.geometry.se3 import invert
from calbench.io.robot_format import robot_from_dict
from calbench.io.stereo_format import stereo_from_dict
from calbench.store import modules as module_repo
from calbench.viz.arm import arm_link_points
from calbench.viz.scene import ModuleScene, draw_harvester, harvester_points
from calbench.viz.view import fit_camera


class Viewer:
    """The viser server and the scene it shows; `refresh()` redraws from the store."""

    def __init__(self, state: AppState) -> None:
        self.state = state
        self.server = viser.ViserServer(host=state.settings.host,
                                        port=state.settings.viser_port, verbose=False)
        self._lock = threading.Lock()
        self.refresh()

    def get_port(self) -> int:
        return int(self.server.get_port())

    def _scene(self, module_id: str) -> ModuleScene | None:
        with self.state.db() as db:
            module = module_repo.get_module(db, module_id=module_id)
            pub = module_repo.current_publication(db, module_id=module_id)
        if module is None:
            return None
        rig = self.state.rigs.get(module_id)
        if pub is not None:
            doc: dict[str, Any] = pub.document
            stereo = stereo_from_dict(doc["stereo"])
            robot, T_b_w, T_w_r = robot_from_dict(doc["robot"]), doc["T_b_w"], doc["T_w_r"]
        elif rig is not None:
            spec_T_w_r = np.eye(4)
            T_w_r = getattr(rig.camera, "T_w_r", lambda: spec_T_w_r)()
            stereo, robot, T_b_w = None, rig.nominal_model(), rig.T_b_w_nominal
        else:
            return None
        T_w_b = invert(np.asarray(T_b_w, dtype=np.float64))
        q = rig.robot.read_joints() if rig is not None else np.zeros(len(robot.joint_names))
        size = (640, 400) if stereo is None else stereo.camera_r.image_size
        K = np.array([[size[0] * 0.8, 0, size[0] / 2], [0, size[0] * 0.8, size[1] / 2], [0, 0, 1]])
        cams = ({"right": (K, size), "left": (K, size)} if stereo is None
                else {"right": stereo.camera_r, "left": stereo.camera_l})
        T_r_l = np.eye(4) if stereo is None else stereo.T_r_l
        return ModuleScene(module_id=module_id, T_w_b=T_w_b, T_w_r=np.asarray(T_w_r), T_r_l=T_r_l,
                           cameras=cams, link_points_w=arm_link_points(robot, q, T_w_b))

    def refresh(self) -> None:
        """Redraw every module."""
        with self._lock:
            scenes = [s for s in (self._scene(m) for m in sorted(self.state.rigs)) if s]
            self.server.scene.reset()
            if scenes:
                draw_harvester(self.server.scene, scenes)
                fit_camera(self.server, harvester_points(scenes))

    def stop(self) -> None:
        self.server.stop()


def start_viewer(state: AppState) -> Viewer:
    """Start the 3D view of the server's modules."""
    return Viewer(state)
