"""The interface every arm model offers to the solvers.

An arm model maps joint readings q (N, n_joints) in rad to the tool point in the base frame
(N, 3) in metres, through a vector of named geometric parameters that a calibration can free.
Models are immutable: `with_parameters` returns a new model.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@runtime_checkable
class ArmModel(Protocol):
    """An arm whose tool position depends on joints and on named geometric parameters.

    parameter_names: names as FORMATS.md writes them ("joints[2].d", "tool[0]", "l1", ...);
    parameters: (P,) values in SI units, in the order of parameter_names;
    lower, upper: (n_joints,) joint limits in rad (-inf/inf where unlimited).
    """

    name: str
    joint_names: Sequence[str]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @property
    def parameter_names(self) -> tuple[str, ...]: ...

    @property
    def parameters(self) -> NDArray[np.float64]: ...

    @property
    def offset_parameter_indices(self) -> NDArray[np.int64]:
        """Indices of the joint-offset parameters (the 'offsets' / 'daily' variant)."""
        ...

    def with_parameters(self, parameters: NDArray[np.float64]) -> ArmModel: ...

    def tool_points(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tool point in the base frame, (N, 3) metres, for joints q (N, n_joints) rad."""
        ...

    def tool_jacobian_parameters(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """d tool_point / d parameters, (N, 3, P), in the base frame."""
        ...

    def link_transforms(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pose of the last link in the base frame, T_b_n, (N, 4, 4)."""
        ...
