"""Repeatability (stability) of repeated measurements of the same points, seed 002 §3.4.

K repetitions of N points: the stability percentage 100 (1 - mean(|p_k - mean_k p| /
|mean_k p - origin|)), the mean and largest deviation of a repetition from its point's mean,
and the ISO 9283 pose repeatability l + 3 S_l. The accuracy of the points against nominal
positions is `solve.verify`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from calbench.errors import InvalidInputError


@dataclass(frozen=True)
class Repeatability:
    """Seed 002 §3.4 stability of K repeated measurements of N points.

    stability_percent: 100 (1 - mean relative deviation); mean_mm, max_mm: deviation of each
    repetition from its point's mean; iso9283_mm: the ISO 9283 pose repeatability l + 3 S_l.
    """

    stability_percent: float
    mean_mm: float
    max_mm: float
    iso9283_mm: float


def repeatability(
    measurements: ArrayLike, origin: ArrayLike = (0.0, 0.0, 0.0)
) -> Repeatability:
    """Stability of repeated measurements (K, N, 3) metres, K >= 2 repetitions of N points;
    relative deviations are taken against the distance of each mean point from `origin`."""
    m = np.asarray(measurements, dtype=np.float64)
    if m.ndim != 3 or m.shape[2] != 3 or m.shape[0] < 2:
        raise InvalidInputError(
            f"measurements must have shape (K >= 2 repetitions, N, 3), got {m.shape}"
        )
    if not np.all(np.isfinite(m)):
        raise InvalidInputError("measurements contain NaN or inf")
    mean = m.mean(axis=0)
    dev = np.linalg.norm(m - mean, axis=2)
    eu = np.linalg.norm(mean - np.asarray(origin, dtype=np.float64), axis=1)
    return Repeatability(
        stability_percent=float(100.0 * (1.0 - np.mean(dev / eu[None, :]))),
        mean_mm=float(dev.mean() * 1e3),
        max_mm=float(dev.max() * 1e3),
        iso9283_mm=float((dev.mean() + 3.0 * dev.std(ddof=1)) * 1e3),
    )
