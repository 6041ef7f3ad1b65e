"""calbench/configurations@1: a set of arm configurations to drive to (docs/formats.md).

A daily check's prerecorded set or a designed set (`calbench plan kinematic`). The document has
exactly FORMATS.md's keys: "format", "robot" (the arm's name), "joint_names", "configurations"
(a list of {"id", "joints"}, joints in rad in the order of joint_names) and, optionally,
"predicted" ({"heldout_rms" m, "sigma" m per axis, "variant"}): the held-out RMS distance to
truth that the set's information predicts (solve/design.py). Readers ignore unknown keys and
refuse a wrong joint count, a non-finite value, a joint value beyond three turns (the set names
its arm but carries no limits: those are checked where the arm is known) or a duplicate id,
naming the configuration.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.io._document import check_format, read_document, write_document
from calbench.io.checks import check_angle, check_positive

FORMAT = "calbench/configurations@1"
VARIANTS = ("full", "offsets")


@dataclass(frozen=True)
class PredictedError:
    """What the set predicts: held-out RMS distance (m) for noise sigma (m per axis) when
    calibrating `variant`."""

    heldout_rms: float
    sigma: float
    variant: str


@dataclass(frozen=True)
class ConfigurationSet:
    """robot: the arm's name; joint_names (n,); ids (N,); joints (N, n) rad; predicted."""

    robot: str
    joint_names: tuple[str, ...]
    ids: tuple[str, ...]
    joints: NDArray[np.float64]
    predicted: PredictedError | None = None


def configurations_to_dict(configs: ConfigurationSet) -> dict[str, Any]:
    """The calbench/configurations@1 document (JSON-ready dict) of a set."""
    doc: dict[str, Any] = {
        "format": FORMAT,
        "robot": configs.robot,
        "joint_names": list(configs.joint_names),
        "configurations": [
            {"id": i, "joints": [float(v) for v in q]}
            for i, q in zip(configs.ids, configs.joints, strict=True)
        ],
    }
    if configs.predicted is not None:
        p = configs.predicted
        doc["predicted"] = {"heldout_rms": float(p.heldout_rms), "sigma": float(p.sigma),
                            "variant": p.variant}
    return doc


def configuration_set(
    robot: str, joint_names: Sequence[str], joints: NDArray[np.float64],
    predicted: PredictedError | None = None,
) -> ConfigurationSet:
    """A set with ids c001, c002, ... for joints (N, n) rad."""
    ids = tuple(f"c{k + 1:03d}" for k in range(len(joints)))
    return ConfigurationSet(robot, tuple(joint_names), ids, np.asarray(joints, np.float64),
                            predicted)


def _finite(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InvalidInputError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def configurations_from_dict(d: Any) -> ConfigurationSet:
    """Read a calbench/configurations@1 document (a dict parsed from JSON)."""
    check_format(d, FORMAT, "configurations")
    robot = d.get("robot")
    names = d.get("joint_names")
    rows = d.get("configurations")
    if not isinstance(robot, str):
        raise InvalidInputError("configurations document: 'robot' must be the arm's name")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise InvalidInputError("configurations document: 'joint_names' must list joint names")
    if not isinstance(rows, list) or not rows:
        raise InvalidInputError("configurations document: 'configurations' must be a non-empty "
                                "list")
    ids: list[str] = []
    joints = []
    for k, row in enumerate(rows):
        if not isinstance(row, Mapping) or not isinstance(row.get("id"), str):
            raise InvalidInputError(f"configurations[{k}] must be an object with a string 'id'")
        cid, q = row["id"], row.get("joints")
        if cid in ids:
            raise InvalidInputError(f"configuration {cid!r} appears twice")
        if not isinstance(q, list) or len(q) != len(names):
            raise InvalidInputError(
                f"configuration {cid!r}: 'joints' must have {len(names)} values "
                f"({', '.join(names)})"
            )
        values = [_finite(v, f"configuration {cid!r} joints") for v in q]
        joints.append([check_angle(v, f"configurations[{k}].joints[{i}] ({cid!r})")
                       for i, v in enumerate(values)])
        ids.append(cid)
    predicted = None
    if d.get("predicted") is not None:
        p = d["predicted"]
        if not isinstance(p, Mapping) or p.get("variant") not in VARIANTS:
            raise InvalidInputError("configurations 'predicted' must be an object with "
                                    "'heldout_rms', 'sigma' and 'variant' ('full' or 'offsets')")
        predicted = PredictedError(
            check_positive(_finite(p.get("heldout_rms"), "predicted.heldout_rms"),
                           "predicted.heldout_rms", "m", zero=True),
            check_positive(_finite(p.get("sigma"), "predicted.sigma"), "predicted.sigma", "m"),
            p["variant"])
    return ConfigurationSet(robot, tuple(names), tuple(ids), np.array(joints), predicted)


def read_configurations(path: str | Path) -> ConfigurationSet:
    """Read a calbench/configurations@1 JSON file; InvalidInputError naming the file."""
    return read_document(path, "configurations", configurations_from_dict)


def write_configurations(path: str | Path, configs: ConfigurationSet) -> None:
    """Write a calbench/configurations@1 JSON file (indented, UTF-8, atomically)."""
    write_document(path, configurations_to_dict(configs))
