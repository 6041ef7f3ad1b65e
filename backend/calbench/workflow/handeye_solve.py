"""The hand-eye step solvers (seed 001): the closed loop of arm, neck and head, on the sphere's
centres logged by a handeye-full or handeye-daily session.

Inputs (plain JSON, workflow/handeye.py freezes them): the as-built arm and neck (robot@1: the
nominal ones for a full calibration, the last published hand-eye calibration for a daily one),
T_e_r (the right camera in the eye frame, 4x4), and the samples: the arm's joints (n,) rad, the
neck's (m,) rad and the sphere's centre in the right camera frame r (3,) m. Each centre is
taken to the eye frame with T_e_r and predicted as T_e_b(c) T_b_n(q) tool
(solve/kinematic_model.py). Experiment 3 of seed 001: half the configurations train, the other
half are held out; the split alternates (even samples train) rather than taking the first half,
because samples gathered by observation follow the operator's path through the workspace.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from calbench.errors import DegenerateDataError
from calbench.geometry.se3 import transform_points
from calbench.io.kinematic_format import result_to_dict
from calbench.io.robot_format import robot_from_dict, robot_to_dict
from calbench.solve.closed_loop import train_and_hold_out
from calbench.solve.kinematic import KinematicDataset
from calbench.workflow.solvers import Context

MIN_SAMPLES = {"full": 40, "offsets": 6}
"""The fewest kept samples each variant solves from: the full closed loop frees about 45
parameters of arm and neck, so 20 training samples (60 equations) is the least that leaves a
residual; the daily fit frees 9 offsets."""

WHY_UNIDENTIFIABLE = (
    "held at the value it started from: ball positions in the camera cannot determine it (the "
    "rank test at generic configurations: it moves the ball as another parameter does, or not "
    "at all; seed 001 fixes the shared root frame and the eye row the same way)"
)


def dataset_of(inputs: Mapping[str, Any], samples: list[Mapping[str, Any]]) -> KinematicDataset:
    """The closed-loop data set of `samples` with the inputs' as-built arm and neck; centres
    taken from r to the eye frame e with T_e_r."""
    T_e_r = np.asarray(inputs["T_e_r"], dtype=np.float64)
    centres_r = np.array([s["centre_r"] for s in samples], dtype=np.float64).reshape(-1, 3)
    return KinematicDataset(
        robot=robot_from_dict(inputs["robot"]),
        joints=np.array([s["joints"] for s in samples], dtype=np.float64),
        points=transform_points(T_e_r, centres_r),
        ids=tuple(str(s["id"]) for s in samples),
        camera_chain=robot_from_dict(inputs["camera_chain"]),
        camera_joints=np.array([s["neck"] for s in samples], dtype=np.float64),
        measurement_frame="camera",
    )


def solve_handeye(inputs: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """A handeye-full ("full": every identifiable DH parameter of arm and neck) or handeye-daily
    ("offsets": the joint offsets of both) calibration with Experiment 3's split (module
    docstring). A kinematic-result@1 document with the camera chain, plus "per_configuration"
    (id, "train" or "heldout", error before and after, m), "train" and "heldout" summaries
    (rms and mean before and after, m), "unidentifiable_why", "robot_before" and
    "camera_chain_before"."""
    variant = str(inputs["variant"])
    samples = list(inputs["samples"])
    if len(samples) < MIN_SAMPLES[variant]:
        raise DegenerateDataError(
            f"a {'full' if variant == 'full' else 'daily'} hand-eye calibration needs at least "
            f"{MIN_SAMPLES[variant]} logged samples, got {len(samples)}: log more configurations"
        )
    dataset = dataset_of(inputs, samples)
    train = np.arange(0, len(samples), 2)
    ctx.progress(0.1, f"calibrating on {len(train)} of {len(samples)} configurations ({variant})")
    report = train_and_hold_out(dataset, variant, train=train)
    ctx.progress(0.9, "evaluating on the held-out configurations")
    doc = result_to_dict(report.result)
    held = np.setdiff1d(np.arange(len(samples)), train)
    rows: list[dict[str, Any]] = []
    for idx, before, after, which in (
        (train, report.train_before, report.train_after, "train"),
        (held, report.held_out_before, report.held_out_after, "heldout"),
    ):
        doc[which] = {"rms_before_m": before.fit.rms, "rms_after_m": after.fit.rms,
                      "mean_before_m": before.fit.mean, "mean_after_m": after.fit.mean,
                      "n": after.fit.n}
        rows += [{"id": str(samples[i]["id"]), "seq": samples[i].get("seq"), "set": which,
                  "before_m": float(before.errors[k]), "after_m": float(after.errors[k])}
                 for k, i in enumerate(idx)]
    doc["per_configuration"] = sorted(rows, key=lambda r: str(r["id"]))
    doc["unidentifiable_why"] = {name: WHY_UNIDENTIFIABLE for name in doc["unidentifiable"]}
    doc["robot_before"] = robot_to_dict(dataset.robot)
    assert dataset.camera_chain is not None
    doc["camera_chain_before"] = robot_to_dict(dataset.camera_chain)
    doc["T_e_r"] = inputs["T_e_r"]
    return doc


HANDEYE_SOLVERS = {"handeye-full": solve_handeye, "handeye-daily": solve_handeye}
