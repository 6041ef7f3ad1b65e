"""The verification solver without the calibration's covariances (a session whose earlier
steps were solved before their results kept them) still gives its error tables, without the
accuracy map; the inputs say so by leaving the map's part out."""

from __future__ import annotations

import numpy as np

from calbench.workflow.inputs import _accuracy_inputs
from calbench.workflow.procedures import PRESS
from calbench.workflow.rig import plate_of
from calbench.workflow.solvers import solve_verification


class _Ctx:
    blobs = None

    def progress(self, fraction: float, message: str) -> None:
        pass


def test_a_verification_without_covariances_has_its_tables_and_no_map() -> None:
    old = {"stereo": {"T_r_l": np.eye(4).tolist()}, "camera-to-world": {"T_w_r": []},
           "kinematic": {"robot": {}}, "integration": {"T_b_w": [], "cov": []}}
    assert _accuracy_inputs(old, plate_of({})) is None
    samples = [{"xy_g": [0.1 * np.cos(a), 0.1 * np.sin(a)], "dx": 1e-4, "dy": 0.0,
                "dial": PRESS, "T_w_g": np.eye(4).tolist(), "model": model}
               for model in ("before", "after") for a in np.linspace(0, 3, 4)]
    out = solve_verification({"samples": samples, "centre_w": [0.0, 0.0, 0.0],
                              "accuracy": None}, _Ctx())
    assert set(out) == {"before", "after"}
    np.testing.assert_allclose(np.asarray(out["after"]["measured_mm"])[:, 0]
                               - np.asarray(out["after"]["target_mm"])[:, 0], 0.1)
