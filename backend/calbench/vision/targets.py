"""Planar calibration targets and their feature points in the target frame.

The target frame has its origin at the centre of the target, x along the rows (to the right in
a frontal view), y down the columns, z into the target (right-handed), so a camera looking at
the printed face sees z pointing away from it. Points are (N, 3) metres with z = 0, ordered
row-major with x fastest, which is the order OpenCV returns chessboard corners in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError


def _grid_points(cols: int, rows: int, pitch: float) -> NDArray[np.float64]:
    xs = (np.arange(cols) - (cols - 1) / 2.0) * pitch
    ys = (np.arange(rows) - (rows - 1) / 2.0) * pitch
    X, Y = np.meshgrid(xs, ys)
    return np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])


@dataclass(frozen=True)
class Checkerboard:
    """A checkerboard with cols x rows inner corners and square side `square` in metres.

    The default is the seed 000 board: 9x6 inner corners (10x7 squares) of 80 mm.
    """

    cols: int = 9
    rows: int = 6
    square: float = 0.08

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2:
            raise InvalidInputError(
                f"a checkerboard needs at least 2x2 inner corners, got {self.cols}x{self.rows}"
            )
        if not self.square > 0:
            raise InvalidInputError(f"square size must be positive, got {self.square} m")

    @property
    def n_points(self) -> int:
        return self.cols * self.rows

    @property
    def extent(self) -> tuple[float, float]:
        """Printed size (width, height) in metres: (cols + 1) x (rows + 1) squares."""
        return ((self.cols + 1) * self.square, (self.rows + 1) * self.square)

    def object_points(self) -> NDArray[np.float64]:
        """Inner corners (cols*rows, 3) in the target frame, metres."""
        return _grid_points(self.cols, self.rows, self.square)


@dataclass(frozen=True)
class DotGrid:
    """A rectangular grid of filled dots, the stereo target of seed 000 §4.2.

    The default is 17 dots along x by 13 along y at 50 mm (x within +-400 mm, y within
    +-300 mm), dots of radius `dot_radius` metres.
    """

    cols: int = 17
    rows: int = 13
    pitch: float = 0.05
    dot_radius: float = 0.008

    @property
    def n_points(self) -> int:
        return self.cols * self.rows

    @property
    def extent(self) -> tuple[float, float]:
        """Printed size (width, height) in metres, one pitch of margin around the dots."""
        return ((self.cols + 1) * self.pitch, (self.rows + 1) * self.pitch)

    def object_points(self) -> NDArray[np.float64]:
        """Dot centres (cols*rows, 3) in the target frame, metres."""
        return _grid_points(self.cols, self.rows, self.pitch)


@dataclass(frozen=True)
class CircularDotArray:
    """Dots on concentric circles about the origin, the verification target of seed 000 §5.

    radii: ring radii in metres; counts: dots per ring (the first dot of each ring on +x);
    an optional centre dot. The origin sits under the robot's home position.
    """

    radii: tuple[float, ...] = (0.1, 0.2, 0.3)
    counts: tuple[int, ...] = (8, 16, 24)
    centre_dot: bool = True
    dot_radius: float = 0.006

    def __post_init__(self) -> None:
        if len(self.radii) != len(self.counts):
            raise InvalidInputError("CircularDotArray needs one dot count per ring radius")

    @property
    def n_points(self) -> int:
        return int(sum(self.counts)) + int(self.centre_dot)

    @property
    def extent(self) -> tuple[float, float]:
        side = 2.0 * (max(self.radii) + 0.05)
        return (side, side)

    def polar_points(self) -> NDArray[np.float64]:
        """(r, theta) of every dot, (N, 2) in metres and rad, in the order of object_points."""
        rings = [np.zeros((1, 2))] if self.centre_dot else []
        for r, n in zip(self.radii, self.counts, strict=True):
            theta = 2.0 * np.pi * np.arange(n) / n
            rings.append(np.column_stack([np.full(n, r), theta]))
        return np.vstack(rings)

    def object_points(self) -> NDArray[np.float64]:
        """Dot centres (N, 3) in the target frame, metres."""
        rt = self.polar_points()
        return np.column_stack(
            [rt[:, 0] * np.cos(rt[:, 1]), rt[:, 0] * np.sin(rt[:, 1]), np.zeros(len(rt))]
        )


PlanarTarget = Checkerboard | DotGrid | CircularDotArray
