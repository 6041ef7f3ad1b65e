"""The hand-eye result as a JSON-ready summary document (what the command line and the API
report of a `solve.handeye.HandEyeResult`).

Keys: "setup", "method", "refined"; both transforms (4x4, metres) under the names of
`HandEyeResult.frames` (eye-in-hand "T_hand_cam", "T_base_target"; eye-to-hand "T_base_cam",
"T_hand_target": long names kept for the readers of these documents, the code's T_t_c, T_b_g
and T_b_c, T_t_g); "std_rotation_rad", "std_translation_m" (RMS over the axes of X's std);
"residual_rms_rad", "residual_rms_m" (of E_i = Z^-1 A_i X B_i); "outliers" (dropped pair
indices); "sigma" (robot rot rad, robot trans m, camera rot rad, camera trans m). A summary,
not the result: no reader.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from calbench.solve.handeye import HandEyeResult


def handeye_to_dict(result: HandEyeResult) -> dict[str, Any]:
    """The summary document of a hand-eye result (module docstring)."""
    x_name, z_name = result.frames
    std_rot, std_trans = result.std_X
    return {
        "setup": result.setup,
        "method": result.method,
        "refined": result.refined,
        x_name: result.X.tolist(),
        z_name: result.Z.tolist(),
        "std_rotation_rad": std_rot,
        "std_translation_m": std_trans,
        "residual_rms_rad": float(np.sqrt(np.mean(result.residual_rot**2))),
        "residual_rms_m": float(np.sqrt(np.mean(result.residual_trans**2))),
        "outliers": list(result.outliers),
        "sigma": list(result.sigma),
    }
