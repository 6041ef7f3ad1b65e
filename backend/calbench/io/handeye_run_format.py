"""calbench/hand-eye@1: what `calbench calibrate hand-eye` writes (docs/hand-eye.md).

The keys of io.handeye_format's summary ("setup", "method", "refined", X and Z under their
names, "std_rotation_rad", "std_translation_m", "residual_rms_rad", "residual_rms_m",
"outliers", "sigma") plus "format"; "pairs" (the number of pose pairs solved);
"time_offset_s" (s added to camera times to get robot times; null for paired files) and
"time_offset_estimated"; "outlier_reasons" (one sentence per entry of "outliers");
"floor" ({"rotation_rad", "translation_m"}: the expected error norm of X at the Cramer-Rao
bound); "floor_ratio" (the solver's predicted error norm over the floor's) and
"closed_form_floor_distance" (the closed form's X from the refined one, in floor units).
A summary, not an input: no reader.
"""

from __future__ import annotations

from typing import Any

from calbench.io.handeye_format import handeye_to_dict
from calbench.solve.handeye_run import HandEyeRun

FORMAT = "calbench/hand-eye@1"


def hand_eye_run_to_dict(run: HandEyeRun) -> dict[str, Any]:
    """The calbench/hand-eye@1 document of a run (module docstring)."""
    def pair(values: tuple[float, float]) -> dict[str, float]:
        return {"rotation_rad": values[0], "translation_m": values[1]}

    return {"format": FORMAT, **handeye_to_dict(run.result),
            "pairs": int(len(run.pairs.T_b_t)),
            "time_offset_s": run.pairs.time_offset,
            "time_offset_estimated": run.pairs.offset_estimated,
            "outlier_reasons": list(run.outlier_reasons),
            "floor": pair(run.floor),
            "floor_ratio": {"rotation": run.floor_ratio[0], "translation": run.floor_ratio[1]},
            "closed_form_floor_distance": {"rotation": run.closed_form_distance[0],
                                           "translation": run.closed_form_distance[1]}}
