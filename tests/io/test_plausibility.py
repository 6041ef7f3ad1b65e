"""Physical plausibility at the boundary (issue 15): each reader refuses, in one pass and in the
order of the document's keys, joint values outside the limits (or beyond three turns), lengths
beyond 100 m or not positive, transforms that are not rigid, weights that are not positive and
ids seen before, naming the field and the sample; the first failing check is the one reported.
A valid document, rounded to five significant digits, still reads."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from bad_input import EXAMPLE_KINDS, example, rounded
from calbench.errors import InvalidInputError
from calbench.io.camera_format import camera_from_dict
from calbench.io.configurations_format import configurations_from_dict
from calbench.io.kinematic_format import (
    dataset_from_dict,
    read_kinematic_dataset,
    result_from_dict,
)
from calbench.io.pose_streams_format import read_pose_csv, read_transform_pairs
from calbench.io.robot_format import robot_from_dict
from calbench.io.stereo_format import stereo_from_dict
from calbench.io.verification_format import polar_table_from_dict

READERS: dict[str, Callable[[Any], Any]] = {
    "robot": robot_from_dict, "kinematic-dataset": dataset_from_dict,
    "kinematic-result": result_from_dict, "camera": camera_from_dict,
    "stereo": stereo_from_dict, "configurations": configurations_from_dict,
}


def _refused(kind: str, change: Callable[[dict], Any], match: str) -> str:
    doc = example(kind)
    change(doc)
    with pytest.raises(InvalidInputError, match=match) as err:
        READERS[kind](doc)
    return str(err.value)


@pytest.mark.parametrize("kind", EXAMPLE_KINDS)
def test_valid_documents_rounded_to_five_digits_still_read(kind: str) -> None:
    READERS[kind](example(kind))
    READERS[kind](rounded(example(kind), 5))


# --- joint values -----------------------------------------------------------------------------

def test_the_issues_joint_reading_of_1e300_rad_names_field_sample_and_limits() -> None:
    doc = example("kinematic-dataset")
    doc["samples"][12]["joints"][0] = 1e300
    lo, hi = doc["robot"]["joints"][0]["lower"], doc["robot"]["joints"][0]["upper"]
    sid = doc["samples"][12]["id"]
    with pytest.raises(InvalidInputError) as err:
        dataset_from_dict(doc)
    assert str(err.value) == (f"samples[12].joints[0]: 1e+300 rad is outside the joint limits "
                              f"[{lo:g}, {hi:g}] (sample {sid!r})")


@pytest.mark.parametrize("past", [1e-3, 0.5, 1e6])
def test_a_joint_reading_past_either_limit_is_refused(past: float) -> None:
    doc = example("kinematic-dataset")
    upper = doc["robot"]["joints"][3]["upper"]
    lower = doc["robot"]["joints"][5]["lower"]
    doc["samples"][2]["joints"][3] = upper + past
    with pytest.raises(InvalidInputError, match=r"samples\[2\]\.joints\[3\]: .* outside the joint"):
        dataset_from_dict(doc)
    doc = example("kinematic-dataset")
    doc["samples"][7]["joints"][5] = lower - past
    with pytest.raises(InvalidInputError, match=r"samples\[7\]\.joints\[5\]"):
        dataset_from_dict(doc)


def test_a_reading_at_the_limit_is_accepted() -> None:
    doc = example("kinematic-dataset")
    doc["samples"][0]["joints"][0] = doc["robot"]["joints"][0]["upper"]
    dataset_from_dict(doc)


def test_a_joint_without_limits_is_held_to_three_turns() -> None:
    doc = example("kinematic-dataset")
    for j in doc["robot"]["joints"]:
        j.pop("lower", None)
        j.pop("upper", None)
    doc["samples"][1]["joints"][2] = 12.0  # two turns: a continuous joint may do that
    dataset_from_dict(doc)
    doc["samples"][1]["joints"][2] = -100.0
    with pytest.raises(InvalidInputError, match=r"samples\[1\]\.joints\[2\]: -100 rad is outside "
                                                r"three turns"):
        dataset_from_dict(doc)


def test_configurations_and_limits_beyond_three_turns_are_refused() -> None:
    _refused("configurations", lambda d: d["configurations"][2]["joints"].__setitem__(4, 1e9),
             r"configurations\[2\]\.joints\[4\] \('c003'\): 1e\+09 rad is beyond three turns")
    _refused("robot", lambda d: d["joints"][1].update(upper=1e300),
             r"joints\[1\]\.upper: 1e\+300 rad is beyond three turns")


# --- lengths and squares ----------------------------------------------------------------------

@pytest.mark.parametrize(("kind", "change", "match"), [
    ("robot", lambda d: d["joints"][2].update(d=1e6), r"joints\[2\]\.d: 1e\+06 m is beyond"),
    ("robot", lambda d: d["tool"].__setitem__(1, -250.0), r"tool\[1\]: -250 m is beyond"),
    ("kinematic-dataset", lambda d: d["samples"][5]["point"].__setitem__(1, 1e300),
     r"samples\[5\]\.point\[1\]: 1e\+300 m is beyond the 100 m"),
    ("camera", lambda d: d["K"][0].__setitem__(0, -800.0),
     r"K\[0\]\[0\] \(fx\) must be a positive"),
    ("camera", lambda d: d.update(image_size=[0, 480]), r"image_size\[0\] \(width\)"),
    ("camera", lambda d: d.update(image_size=[640.5, 480]), r"whole number of pixels"),
    ("camera", lambda d: d["K"][2].__setitem__(2, 2.0), r"K must be \[\[fx, s, cx\]"),
    ("stereo", lambda d: d["T_r_l"][0].__setitem__(3, 5e3), r"T_r_l\[0\]\[3\]: 5000 m is beyond"),
    ("configurations", lambda d: d["predicted"].update(sigma=-0.001),
     r"predicted\.sigma: -0\.001 m must be positive"),
])
def test_lengths_beyond_the_bench_or_not_positive_are_refused(kind, change, match) -> None:
    _refused(kind, change, match)


def test_named_arm_parameters_are_bounded() -> None:
    from calbench.io.robot_format import robot_to_dict
    from calbench.robot.presets import kiwifruit_arm_nominal

    doc = json.loads(json.dumps(robot_to_dict(kiwifruit_arm_nominal())))
    doc["parameters"]["l2"] = 1e5
    with pytest.raises(InvalidInputError, match=r"parameters\.l2: 100000 m is beyond"):
        robot_from_dict(doc)
    doc = json.loads(json.dumps(robot_to_dict(kiwifruit_arm_nominal())))
    doc["parameters"]["theta2_offset"] = 1e3
    with pytest.raises(InvalidInputError, match=r"theta2_offset: 1000 rad is beyond three turns"):
        robot_from_dict(doc)


def test_a_pose_stream_position_beyond_the_bench_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "robot.csv"
    path.write_text("0 1 2 3 0 0 0 1\n0.1 1 2e9 3 0 0 0 1\n0.2 1 2 3 0 0 0 1\n")
    with pytest.raises(InvalidInputError, match=r"robot.csv, line 2: position 1 2e\+09 3 m"):
        read_pose_csv(path)


# --- rigid transforms -------------------------------------------------------------------------

def _scale(key: str, factor: float = 2.0) -> Callable[[dict], None]:
    def change(d: dict) -> None:
        T = np.array(d[key])
        T[:3, :3] *= factor
        d[key] = T.tolist()
    return change


@pytest.mark.parametrize(("kind", "change", "match"), [
    ("kinematic-dataset", _scale("T_measurement_base"),
     r"T_measurement_base is not a rigid transform: its rotation is not orthonormal"),
    ("kinematic-result", _scale("T_measurement_base", 1.01), r"T_measurement_base is not a rigid"),
    ("stereo", _scale("T_r_l", -1.0), r"T_r_l is not a rigid transform: its rotation is a refl"),
    ("kinematic-dataset", lambda d: d["T_measurement_base"][3].__setitem__(0, 0.5),
     r"T_measurement_base is not a rigid transform: its last row is 0.5 0 0 1"),
    ("kinematic-dataset", lambda d: d.update(T_measurement_base=[[1, 0, 0], [0, 1, 0]]),
     r"T_measurement_base must be a 4x4 matrix"),
])
def test_transforms_that_are_not_rigid_are_refused(kind, change, match) -> None:
    _refused(kind, change, match)


def test_a_transform_pair_that_is_not_rigid_is_named(tmp_path: Path) -> None:
    path = tmp_path / "pairs.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("frameCount", 2)
    for i in range(2):
        fs.write(f"T1_{i}", np.eye(4))
        fs.write(f"T2_{i}", np.diag([1.0, 1.0, 1.0, 1.0]) * (2.0 if i == 1 else 1.0))
    fs.release()
    with pytest.raises(InvalidInputError, match=r"pairs.yml: T2_1 is not a rigid transform"):
        read_transform_pairs(path)


# --- weights and other quantities that must be positive ---------------------------------------

@pytest.mark.parametrize(("kind", "change", "match"), [
    ("kinematic-dataset", lambda d: d["samples"][3].update(weight=0), "weight must be positive"),
    ("kinematic-dataset", lambda d: d["samples"][3].update(weight=-2.5), "weight must be positive"),
    ("kinematic-result", lambda d: d["parameters"][0].update(std=-1.0),
     r"parameters\[0\]\.std: -1 must be at least 0"),
    ("kinematic-result", lambda d: d["fit"].update(rms=-0.001), r"fit\.rms: -0\.001 m must be"),
    ("kinematic-result", lambda d: d["samples"][4].update(error=float("nan")),
     r"samples\[4\]\.error must be a finite number"),
    ("stereo", lambda d: d.update(rms_px=-0.3), r"rms_px: -0\.3 px must be at least 0"),
])
def test_weights_and_sizes_must_be_positive(kind, change, match) -> None:
    _refused(kind, change, match)


def test_verification_statistics_must_be_finite_and_ranges_not_negative() -> None:
    table = {row: {"mean": 1.0, "max": 2.0, "range": 1.5} for row in ("r_mm", "theta_deg", "z_mm")}
    polar_table_from_dict(table)
    table["theta_deg"]["range"] = -1.0
    with pytest.raises(InvalidInputError, match=r"theta_deg\.range: -1 must be at least 0"):
        polar_table_from_dict(table)
    table["theta_deg"]["range"] = 1.0
    table["z_mm"]["mean"] = math.inf
    with pytest.raises(InvalidInputError, match=r"z_mm\.mean must be a finite number"):
        polar_table_from_dict(table)


# --- unique ids -------------------------------------------------------------------------------

@pytest.mark.parametrize(("kind", "change", "match"), [
    ("kinematic-dataset", lambda d: d["samples"][9].update(id=d["samples"][4]["id"]),
     r"samples\[9\]: sample id .* appears more than once"),
    ("kinematic-result", lambda d: d["samples"][9].update(id=d["samples"][4]["id"]),
     r"samples\[9\]: id .* appears more than once"),
    ("configurations", lambda d: d["configurations"][3].update(id="c001"), "'c001' appears twice"),
    ("robot", lambda d: d["joints"][4].update(name=d["joints"][1]["name"]),
     r"joints\[4\]\.name: joint name .* appears more than once"),
])
def test_ids_must_be_unique(kind, change, match) -> None:
    _refused(kind, change, match)


# --- the first failing check is the one reported ---------------------------------------------

def test_the_first_failing_check_of_a_document_is_reported_one_fix_at_a_time(
    tmp_path: Path,
) -> None:
    """Five faults, in the order of the keys (robot, T_measurement_base, samples by index and,
    within a sample, id, joints, point, weight): each fix reveals the next, in that order."""
    doc = example("kinematic-dataset")
    good = example("kinematic-dataset")
    doc["robot"]["joints"][2]["a"] = 1e4                      # 1: the robot
    doc["T_measurement_base"][0][0] = 2.0                     # 2: the prior
    doc["samples"][3]["point"][2] = -1e3                      # 3: an early sample's point
    doc["samples"][3]["weight"] = -1.0                        # 4: ... then its weight
    doc["samples"][6]["id"] = doc["samples"][1]["id"]         # 5: a later duplicate id
    doc["samples"][6]["joints"][0] = 1e300                    #    (its joints come after)
    doc["samples"][20]["joints"][1] = math.nan                # 6: a later sample
    fixes = [
        (r"joints\[2\]\.a: 10000 m", lambda: doc["robot"]["joints"][2].update(a=good["robot"][
            "joints"][2]["a"])),
        (r"T_measurement_base is not a rigid", lambda: doc.update(
            T_measurement_base=good["T_measurement_base"])),
        (r"samples\[3\]\.point\[2\]: -1000 m", lambda: doc["samples"][3].update(
            point=good["samples"][3]["point"])),
        (r"sample '.*': weight must be positive", lambda: doc["samples"][3].pop("weight")),
        (r"samples\[6\]: sample id", lambda: doc["samples"][6].update(id="fresh")),
        (r"samples\[6\]\.joints\[0\]: 1e\+300 rad", lambda: doc["samples"][6].update(
            joints=good["samples"][6]["joints"])),
        (r"joints contains nan", lambda: doc["samples"][20].update(
            joints=good["samples"][20]["joints"])),
    ]
    path = tmp_path / "dataset.json"
    for match, fix in fixes:
        path.write_text(json.dumps(doc))
        with pytest.raises(InvalidInputError, match=match):
            read_kinematic_dataset(path)
        fix()
    path.write_text(json.dumps(doc))
    assert read_kinematic_dataset(path).n_samples == len(good["samples"])
