"""Which parameters a data set can determine: column scaling and a rank-revealing test.

The linearised model (seed 000 Eq. 14-15) dy = J dx determines dx only along the column
space of J. Columns are first scaled to unit norm (so metres and radians compare), then taken
in a priority order and kept when they add a direction to the span of those kept before: a
Householder QR without pivoting in that order, whose diagonal |R_kk| is the sine of the
angle between column k and the span of the earlier ones. The order decides which member of
a dependent set is dropped: the base pose and the tool point come first, so for a serial arm
measured at its tool point the first joint's offset and d are absorbed by the base and the
last joint's by the tool (ANCHORS.md: 31 of 37 for a 7-DOF arm), and those are the ones held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

RANK_TOL = 1e-6
ZERO_COLUMN = 1e-10


@dataclass(frozen=True)
class Identifiability:
    """kept: indices of the identifiable columns, in input order; dropped: the others;
    sine: (M,) the sine of each column's angle to the span of the kept columns before it
    (0 for an exactly dependent column); rank: len(kept)."""

    kept: NDArray[np.int64]
    dropped: NDArray[np.int64]
    sine: NDArray[np.float64]

    @property
    def rank(self) -> int:
        return int(self.kept.size)


def identifiable_columns(J: NDArray[np.float64], *, tol: float = RANK_TOL) -> Identifiability:
    """Split the columns of J (R, M) into identifiable ones and dependent ones, in order.

    J: the stacked (weighted) Jacobian of the residuals with respect to the candidate
    parameters, columns in priority order (earlier columns are kept in preference). A column
    is dropped when, after unit scaling, its distance to the span of the kept earlier columns
    is below `tol`, or when its norm is below ZERO_COLUMN times the largest (no effect).
    """
    norms = np.linalg.norm(J, axis=0)
    # A parameter without effect gives a column of rounding noise, whose unit scaling would
    # be a random direction: treat it as zero (e.g. a joint offset with the tool on its axis).
    zero = norms <= ZERO_COLUMN * max(float(norms.max(initial=0.0)), np.finfo(float).tiny)
    scaled = np.where(zero, 0.0, J / np.where(zero, 1.0, norms))
    # |R_kk| of the QR of the scaled columns in order is column k's distance to the span of
    # columns 0..k-1; a dropped column lies (within tol) in that span, so it adds nothing.
    if scaled.shape[0] < scaled.shape[1]:  # fewer equations than parameters: pad, R is square
        scaled = np.vstack([scaled, np.zeros((scaled.shape[1] - scaled.shape[0], J.shape[1]))])
    sine = np.abs(np.diag(np.linalg.qr(scaled, mode="r")))
    sine = np.where(zero, 0.0, sine)
    kept = np.flatnonzero(sine > tol)
    kept_arr = kept.astype(np.int64)
    dropped = np.setdiff1d(np.arange(J.shape[1]), kept_arr)
    return Identifiability(kept=kept_arr, dropped=dropped, sine=sine)
