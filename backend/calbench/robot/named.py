"""The common frame of arm models whose geometry is a fixed tuple of named scalars.

The kiwifruit arm and the RV-M1 carry their geometry as a vector of named parameters
(FORMATS.md: `"parameters": {"l1": ..., ...}`) and joint limits on the readings; this base holds
them immutably and gives the ArmModel parameter interface, so each model writes only its
forward and inverse kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError


@dataclass(frozen=True, eq=False)
class NamedParameterArm:
    """An arm with `values` (P,) in the order of PARAMETER_NAMES (m, rad) and joint limits
    `lower`, `upper` (N_JOINTS,) on the readings q in rad."""

    PARAMETER_NAMES: ClassVar[tuple[str, ...]] = ()
    N_JOINTS: ClassVar[int] = 0
    KIND: ClassVar[str] = "arm"

    name: str
    values: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    def __post_init__(self) -> None:
        n_par, n_j = len(self.PARAMETER_NAMES), self.N_JOINTS
        values = np.array(self.values, dtype=np.float64).reshape(-1)
        if values.shape != (n_par,) or not np.all(np.isfinite(values)):
            raise InvalidInputError(
                f"{self.KIND} '{self.name}' needs {n_par} finite parameters "
                f"({', '.join(self.PARAMETER_NAMES)})"
            )
        self._check_values(values)
        lower = np.array(self.lower, dtype=np.float64).reshape(-1)
        upper = np.array(self.upper, dtype=np.float64).reshape(-1)
        if lower.shape != (n_j,) or upper.shape != (n_j,) or np.any(lower > upper):
            raise InvalidInputError(f"{self.KIND} '{self.name}': limits must be {n_j} intervals")
        for arr in (values, lower, upper):
            arr.setflags(write=False)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    def _check_values(self, values: NDArray[np.float64]) -> None:
        """Model-specific checks of the parameter vector; raise InvalidInputError."""

    @classmethod
    def from_parameters(
        cls, name: str, parameters: dict[str, float], lower: ArrayLike, upper: ArrayLike
    ) -> Self:
        """Build from a {name: value} dict holding every one of PARAMETER_NAMES."""
        missing = [n for n in cls.PARAMETER_NAMES if n not in parameters]
        if missing:
            raise InvalidInputError(f"{cls.KIND} '{name}' lacks parameters {missing}")
        values = np.array([parameters[n] for n in cls.PARAMETER_NAMES])
        return cls(name, values, np.asarray(lower), np.asarray(upper))

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        assert isinstance(other, NamedParameterArm)
        return (
            self.name == other.name
            and tuple(getattr(self, "joint_names", ())) == tuple(getattr(other, "joint_names", ()))
            and np.array_equal(self.values, other.values)
            and np.array_equal(self.lower, other.lower)
            and np.array_equal(self.upper, other.upper)
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def n_joints(self) -> int:
        return self.N_JOINTS

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.PARAMETER_NAMES

    @property
    def parameters(self) -> NDArray[np.float64]:
        return self.values.copy()

    @property
    def parameter_dict(self) -> dict[str, float]:
        return dict(zip(self.PARAMETER_NAMES, self.values.tolist(), strict=True))

    def with_parameters(self, parameters: ArrayLike) -> Self:
        """A copy with the parameter vector (P,) replaced (order of PARAMETER_NAMES)."""
        return replace(self, values=np.asarray(parameters, dtype=np.float64))
