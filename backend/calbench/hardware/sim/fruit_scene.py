"""Fruit before a simulated module's rig: the scene its preset grows, and one capture of it.

Kiwifruit clusters under the canopy above the plate for the kiwifruit modules (and the
harvester's), red chilies on foliage before the rig for the RV-M1 and Robonaut (`fruit.py`
draws and renders them). The rig sees the scene only for the capture, then the plate again.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from calbench.hardware.protocols import StereoFrame
from calbench.hardware.sim.fruit import FruitScene, kiwifruit_canopy, red_chilies

if TYPE_CHECKING:  # the module holds the rig; a fruit scene only shows itself to it
    from calbench.hardware.sim.module import SimModule


def fruit_scene(module: SimModule, rng: np.random.Generator) -> FruitScene:
    """A fresh fruit scene for the module's preset (module docstring), in the world frame."""
    if module.spec.preset in ("kiwifruit", "harvester"):
        return kiwifruit_canopy(rng, centre_w=module.spec.T_w_ref[:3, 3])
    return red_chilies(rng, T_w_r=module.rig.T_w_r())


def fruit_view(module: SimModule, rng: np.random.Generator) -> tuple[StereoFrame, FruitScene]:
    """One stereo capture of a fresh fruit scene and the scene (its `positions_w` are the
    true fruit centres); the rig sees the plate again afterwards."""
    scene = fruit_scene(module, rng)
    module.show(scene)
    try:
        return module.rig.capture(), scene
    finally:
        module.show(None)
