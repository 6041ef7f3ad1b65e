"""The integration result (T_b_w from points known in the world and base frames) as a
JSON-ready summary document (what the command line and the API report of a
`solve.integration.IntegrationResult`).

Keys: "T_b_w" (4x4, metres); "rigid": {"rms", "max" (m), "std_rotation_rad",
"std_translation_m"}; "linear": {"rms", "max" (m), "rank"} or null, with "linear_reason"
saying why it is null (points in one plane); "comparison" (when the linear fit ran):
"rotation_diff_rad", "translation_diff_m", "rms_ratio", "orthogonality_error", "det". A
summary, not the result: no reader.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from calbench.solve.integration import IntegrationResult


def integration_to_dict(result: IntegrationResult) -> dict[str, Any]:
    """The summary document of an integration result (module docstring)."""
    rigid, linear = result.rigid, result.linear
    out: dict[str, Any] = {
        "T_b_w": result.T_b_w.tolist(),
        "rigid": {"rms": rigid.rms, "max": float(rigid.residuals.max()),
                  "std_rotation_rad": rigid.std_rotation,
                  "std_translation_m": rigid.std_translation},
        "linear": None if linear is None else {
            "rms": linear.rms, "max": float(linear.residuals.max()), "rank": linear.rank},
        "linear_reason": result.linear_reason,
    }
    if result.comparison is not None:
        out["comparison"] = asdict(result.comparison)
    return out
