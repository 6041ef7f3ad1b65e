"""Planar calibration targets and their feature points in the target frame.

The boards people own besides the seed's: `CharucoTarget` (OpenCV's ChArUco board, each inner
corner carrying its id) and `CircleGrid` (symmetric and asymmetric circle grids as OpenCV's
`findCirclesGrid` reads them). `Board` is any target that a calibration command takes.

The target frame has its origin at the centre of the target, x along the rows (to the right in
a frontal view), y down the columns, z into the target (right-handed), so a camera looking at
the printed face sees z pointing away from it. Points are (N, 3) metres with z = 0, ordered
row-major with x fastest, which is the order OpenCV returns chessboard corners in.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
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

ARUCO_DICTIONARIES = tuple(
    sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and n == n.upper())
)
"""OpenCV's predefined ArUco dictionary names (`cv2.aruco.DICT_*`)."""


def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The predefined dictionary `name` (e.g. "DICT_6X6_250"); InvalidInputError if unknown."""
    if name.upper() not in ARUCO_DICTIONARIES:
        raise InvalidInputError(
            f"unknown ArUco dictionary {name!r}; use an OpenCV name such as DICT_6X6_250 "
            f"(one of {', '.join(ARUCO_DICTIONARIES)})"
        )
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name.upper()))


@dataclass(frozen=True)
class CharucoTarget:
    """A ChArUco board of cols x rows squares (as OpenCV's `CharucoBoard` counts them) of side
    `square`, with ArUco markers of side `marker` (metres) from `dictionary` in the white ones.

    The top-left square is black, as `cv2.aruco.CharucoBoard.generateImage` draws it. Its
    (cols - 1) x (rows - 1) inner corners are the feature points; corner id k is OpenCV's
    (row-major from the top-left), so a view that sees only part of the board still names
    each corner it sees.
    """

    cols: int = 5
    rows: int = 7
    square: float = 0.04
    marker: float = 0.02
    dictionary: str = "DICT_6X6_250"

    def __post_init__(self) -> None:
        if self.cols < 3 or self.rows < 3:
            raise InvalidInputError(
                f"a ChArUco board needs at least 3x3 squares, got {self.cols}x{self.rows}"
            )
        if not self.square > 0:
            raise InvalidInputError(f"square size must be positive, got {self.square} m")
        if not 0 < self.marker < self.square:
            raise InvalidInputError(
                f"the marker side ({self.marker} m) must be positive and smaller than the "
                f"square ({self.square} m): the marker is the ArUco marker inside a white square"
            )
        n_dict = aruco_dictionary(self.dictionary).bytesList.shape[0]
        if self.n_markers > n_dict:
            raise InvalidInputError(
                f"a {self.cols}x{self.rows} ChArUco board has {self.n_markers} markers but "
                f"{self.dictionary} only {n_dict}; choose a larger dictionary"
            )

    @property
    def n_markers(self) -> int:
        return (self.cols * self.rows) // 2

    @property
    def n_points(self) -> int:
        return (self.cols - 1) * (self.rows - 1)

    @property
    def extent(self) -> tuple[float, float]:
        """Printed size (width, height) in metres of the squares."""
        return (self.cols * self.square, self.rows * self.square)

    def cv_board(self) -> cv2.aruco.CharucoBoard:
        """The equivalent `cv2.aruco.CharucoBoard` (its frame: origin at the top-left corner)."""
        return cv2.aruco.CharucoBoard(
            (self.cols, self.rows), self.square, self.marker, aruco_dictionary(self.dictionary)
        )

    def object_points(self) -> NDArray[np.float64]:
        """Inner corners ((cols-1)*(rows-1), 3) in the target frame, metres; row k is id k."""
        return _grid_points(self.cols - 1, self.rows - 1, self.square)


@dataclass(frozen=True)
class CircleGrid:
    """A grid of filled circles as OpenCV's `findCirclesGrid` reads it (patternSize (cols,
    rows): cols circles per row, rows rows).

    Symmetric: centres at the corners of a square lattice of pitch `spacing`. Asymmetric
    (OpenCV's "acircles"): row i holds cols circles at x = (2 j + i mod 2) spacing, y = i
    spacing, so a row's circles are 2 spacing apart and alternate rows are offset by one
    spacing (OpenCV's sample convention). dot_radius: metres (None: a quarter of the nearest
    neighbours' distance: spacing / 4, or spacing * sqrt(2) / 4 for the asymmetric grid).
    correct_centroids: whether a calibration removes the dots' centroid bias (`dot_radius`).
    """

    cols: int = 4
    rows: int = 11
    spacing: float = 0.02
    asymmetric: bool = True
    dot_radius: float | None = None
    correct_centroids: bool = True

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2 or self.cols * self.rows < 6:
            raise InvalidInputError(
                f"a circle grid needs at least 2x2 circles and 6 in all, got "
                f"{self.cols}x{self.rows}"
            )
        if not self.spacing > 0:
            raise InvalidInputError(f"circle spacing must be positive, got {self.spacing} m")
        if self.dot_radius is not None and not 0 < self.dot_radius < self.neighbour / 2:
            raise InvalidInputError(
                f"the dot radius must be positive and below half the distance between "
                f"neighbouring circles ({self.neighbour / 2:.4g} m), got {self.dot_radius} m"
            )

    @property
    def neighbour(self) -> float:
        """Distance between nearest circle centres, metres."""
        return self.spacing * (np.sqrt(2.0) if self.asymmetric else 1.0)

    @property
    def half_turn(self) -> bool:
        """Whether a half turn about the centre maps the grid onto itself (always for the
        symmetric grid; for the asymmetric one when it has an even number of rows)."""
        return not self.asymmetric or self.rows % 2 == 0

    @property
    def radius(self) -> float:
        """The circles' radius in metres (`dot_radius` or its default)."""
        return self.dot_radius if self.dot_radius is not None else self.neighbour / 4.0

    @property
    def n_points(self) -> int:
        return self.cols * self.rows

    @property
    def extent(self) -> tuple[float, float]:
        """Printed size (width, height) in metres: the centres' span plus a spacing each side."""
        span = self._cv_points().max(axis=0)
        return (float(span[0]) + 2 * self.spacing, float(span[1]) + 2 * self.spacing)

    def _cv_points(self) -> NDArray[np.float64]:
        i, j = np.divmod(np.arange(self.cols * self.rows), self.cols)  # row i, column j
        x = (2 * j + i % 2) * self.spacing if self.asymmetric else j * self.spacing
        return np.column_stack([x, i * self.spacing]).astype(np.float64)

    def object_points(self) -> NDArray[np.float64]:
        """Circle centres (cols*rows, 3) in the target frame (centred), metres, in the order
        `findCirclesGrid` returns them (row by row)."""
        p = self._cv_points()
        p = p - (p.max(axis=0) + p.min(axis=0)) / 2.0
        return np.column_stack([p, np.zeros(len(p))])


Board = Checkerboard | DotGrid | CharucoTarget | CircleGrid
"""Any board a calibration command takes (`--board chessboard|dotgrid|charuco|circles|
acircles`)."""


def board_name(board: Board) -> str:
    """The `--board` name of a board: chessboard, dotgrid, charuco, circles or acircles."""
    if isinstance(board, CircleGrid):
        return "acircles" if board.asymmetric else "circles"
    if isinstance(board, CharucoTarget):
        return "charuco"
    return "dotgrid" if isinstance(board, DotGrid) else "chessboard"


def dot_radius(board: Board) -> float:
    """Radius in metres of a dot board's dots (for the centroid correction); 0 for boards
    whose features are corners."""
    if isinstance(board, CircleGrid):
        return board.radius if board.correct_centroids else 0.0
    return board.dot_radius if isinstance(board, DotGrid) else 0.0
