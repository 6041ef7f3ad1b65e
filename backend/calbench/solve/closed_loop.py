"""Closed-loop hand-eye calibration (seed 001): train on part of a data set, test on the rest.

The data set carries the arm and the camera (neck) chain: each sample's fixture centre is
measured in the camera frame and predicted as T_e_b(c_i) @ T_b_n(q_i) @ tool
(kinematic_model.py). 'full' frees the identifiable parameters of both chains, 'daily' (=
'offsets') the joint offsets of both. Experiment 3 of seed 001: calibrate on the first half
of the configurations, report the mean error on them and on the half not used for training.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.solve.kinematic import (
    Evaluation,
    KinematicDataset,
    KinematicResult,
    ParameterMask,
    calibrate,
    evaluate,
)


@dataclass(frozen=True)
class HoldOutReport:
    """Errors before and after calibration on the training and the held-out samples."""

    result: KinematicResult
    train_before: Evaluation
    train_after: Evaluation
    held_out_before: Evaluation
    held_out_after: Evaluation


def train_and_hold_out(
    dataset: KinematicDataset,
    variant: str | ParameterMask = "offsets",
    *,
    train: Sequence[int] | NDArray[np.int64] | None = None,
    **calibrate_options: Any,
) -> HoldOutReport:
    """Calibrate on the `train` samples (default the first half, as seed 001 Experiment 3)
    and evaluate on them and on the others. Distances in metres; calibrate_options go to
    calibrate (ties, loss, method, ...)."""
    n = dataset.n_samples
    train_idx = np.arange(n // 2) if train is None else np.unique(np.asarray(train, np.int64))
    if train_idx.size == 0 or train_idx.size == n or train_idx.min() < 0 or train_idx.max() >= n:
        raise InvalidInputError(
            f"the training samples must be a proper, non-empty subset of the {n} samples"
        )
    held_idx = np.setdiff1d(np.arange(n), train_idx)
    train_set, held_set = dataset.subset(train_idx), dataset.subset(held_idx)
    result = calibrate(train_set, variant, **calibrate_options)
    return HoldOutReport(
        result=result,
        train_before=evaluate(dataset.robot, train_set),
        train_after=result.evaluation,
        held_out_before=evaluate(dataset.robot, held_set),
        held_out_after=evaluate(result, held_set),
    )
