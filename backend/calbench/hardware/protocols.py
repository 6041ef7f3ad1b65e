"""The adapter protocols a site's robots and cameras implement (FORMATS.md).

The workflow talks to a `Robot` and a `StereoCamera` only through these; the simulator and the
real drivers are interchangeable. Joint values are rad, times are seconds, images are uint8 BGR
arrays of shape (height, width, 3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class StereoFrame:
    """One stereo capture: left and right uint8 BGR images (H, W, 3) and the time t in s."""

    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    t: float


@runtime_checkable
class Robot(Protocol):
    """An arm driven joint by joint."""

    joint_names: Sequence[str]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    def read_joints(self) -> NDArray[np.float64]:
        """Joint readings in rad, as the encoders report them."""
        ...

    def move_to(self, q: NDArray[np.float64], *, speed: float = 1.0) -> None:
        """Move to q (rad) and block until settled; raise LimitError before moving if q is
        outside the limits."""
        ...

    def home(self) -> None: ...

    def stop(self) -> None:
        """Stop at once; safe to call from another thread."""
        ...


@runtime_checkable
class StereoCamera(Protocol):
    """A synchronised pair of cameras."""

    image_size: tuple[int, int]

    def capture(self) -> StereoFrame: ...
