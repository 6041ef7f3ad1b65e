"""The calibrated arm's parameter covariance (`solve.uncertainty.ArmUncertainty`) as a JSON-ready
mapping, kept beside a kinematic result and in a published calibration so that the transform
endpoint can add the arm's term to point_base_std.

Keys: "parameters" (P,) the free parameter groups' names (tied names joined by ", "); "G"
(C, P) the candidate deltas per parameter (kinematic_model.Layout's candidates, in its order,
for the arm the mapping is read with); "cov" (P, P) their covariance, m^2, m rad and rad^2.
The arm itself is not repeated: the document that holds the mapping holds it ("robot").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from calbench.errors import InvalidInputError
from calbench.io._document import numeric_array
from calbench.robot.model import ArmModel, KinematicArm
from calbench.solve.uncertainty import ArmUncertainty

KIND = "arm uncertainty"


def arm_uncertainty_to_dict(unc: ArmUncertainty) -> dict[str, Any]:
    """The mapping of `unc` (module docstring); its robot is left out."""
    return {"parameters": list(unc.parameter_names), "G": unc.G.tolist(),
            "cov": unc.cov.tolist()}  # fmt: skip


def arm_uncertainty_from_dict(d: Mapping[str, Any], robot: ArmModel) -> ArmUncertainty:
    """The ArmUncertainty of mapping `d` for the calibrated `robot` (the document's own);
    InvalidInputError naming what is wrong (shapes that disagree with each other or with the
    robot's parameters, a covariance that is not symmetric positive semi-definite)."""
    if not isinstance(d, Mapping):
        raise InvalidInputError(f"the {KIND} must be a JSON object")
    if not isinstance(robot, KinematicArm):
        raise InvalidInputError(f"{robot.name!r} has no inverse kinematics to place points with")
    names = d.get("parameters")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise InvalidInputError(f"{KIND}: 'parameters' must be a list of names")
    P = len(names)
    G = numeric_array(d, "G", (), KIND)
    cov = numeric_array(d, "cov", (P, P), KIND)
    if G.ndim != 2 or G.shape[1] != P:
        raise InvalidInputError(f"{KIND}: 'G' must have shape (C, {P}), got {G.shape}")
    scale = max(float(np.abs(cov).max(initial=0.0)), np.finfo(float).tiny)
    if not np.allclose(cov, cov.T, rtol=0.0, atol=1e-9 * scale):
        raise InvalidInputError(f"{KIND}: 'cov' is not symmetric")
    if P and np.linalg.eigvalsh(cov).min() < -1e-9 * scale:
        raise InvalidInputError(f"{KIND}: 'cov' is not positive semi-definite")
    unc = ArmUncertainty(robot, tuple(names), G, cov)
    try:  # G's rows are the candidates of this arm's layout: one evaluation checks the count
        unc.jacobian(np.zeros(len(robot.joint_names)))
    except ValueError as exc:
        raise InvalidInputError(f"{KIND}: 'G' has {G.shape[0]} rows, which are not the "
                                f"candidate parameters of {robot.name!r}") from exc
    return unc
