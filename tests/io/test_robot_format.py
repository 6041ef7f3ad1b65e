"""calbench/robot@1 read/write: round trips of all three arm types and clear errors."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.io.robot_format import read_robot, robot_from_dict, robot_to_dict, write_robot
from calbench.robot.dh import DHChain, DHJoint
from calbench.robot.presets import kiwifruit_arm_nominal, robonaut_arm_truth, rvm1_nominal
from shared_data import SHARED_DATA

DATASET = SHARED_DATA / "rosi-kinematic-2axis-positioner/calbench_kinematic_dataset.json"


@pytest.mark.parametrize("make", [robonaut_arm_truth, kiwifruit_arm_nominal, rvm1_nominal])
def test_round_trip_through_json_keeps_the_model(make, tmp_path: Path) -> None:
    model = make()
    path = tmp_path / "robot.json"
    write_robot(path, model)
    back = read_robot(path)
    assert back == model
    q = np.random.default_rng(0).uniform(model.lower, model.upper, size=(5, len(model.joint_names)))
    np.testing.assert_array_equal(back.tool_points(q), model.tool_points(q))
    assert json.loads(path.read_text())["format"] == "calbench/robot@1"


def test_dh_document_has_the_formats_md_shape() -> None:
    chain = DHChain(
        "two", (DHJoint("a", 0.1, 0.2, 0.3, 0.4, -1.0, 1.0), DHJoint("b", 0, 0, 0.5, 0)), "standard"
    )
    doc = robot_to_dict(chain)
    assert doc["type"] == "dh" and doc["convention"] == "standard"
    assert doc["joints"][0] == {
        "name": "a", "theta_offset": 0.1, "d": 0.2, "a": 0.3, "alpha": 0.4,
        "lower": -1.0, "upper": 1.0,
    }  # fmt: skip
    assert "lower" not in doc["joints"][1]  # unlimited
    assert robot_from_dict(json.loads(json.dumps(doc))).joints[1].upper == np.inf


def test_kiwifruit_document_carries_named_parameters() -> None:
    doc = robot_to_dict(kiwifruit_arm_nominal())
    assert doc["type"] == "kiwifruit-fourbar"
    assert doc["parameters"]["l2"] == 0.6 and doc["parameters"]["theta3_offset"] == -np.pi / 2
    assert [j["name"] for j in doc["joints"]] == ["theta1", "theta2", "theta3"]


@pytest.mark.skipif(not DATASET.exists(), reason="shared real data not present")
def test_reads_the_real_two_axis_positioner_dataset_robot() -> None:
    doc = json.loads(DATASET.read_text())["robot"]
    chain = robot_from_dict(doc)
    assert isinstance(chain, DHChain) and chain.n_joints == 2 and chain.convention == "standard"
    np.testing.assert_allclose(chain.tool, [0.17, -0.65, 0.5])


def _bad(doc: dict, **changes) -> dict:
    out = copy.deepcopy(doc)
    out.update(changes)
    return out


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "calbench/robot@2"}, r"unsupported robot format version 'calbench/robot@2'"),
        ({"format": "calbench/camera@1"}, r"not a calbench/robot@1 document"),
        ({"type": "scara"}, r"unknown type 'scara' \(known: dh, kiwifruit-fourbar, rvm1\)"),
        ({"convention": "craig"}, r"'convention' must be 'standard' or 'modified'"),
        ({"tool": [0.0, 0.1]}, r"'tool' must be 3 numbers"),
        ({"joints": []}, r"'joints' must be a non-empty list"),
    ],
)
def test_bad_dh_documents_are_refused_by_name(change: dict, message: str) -> None:
    doc = robot_to_dict(robonaut_arm_truth())
    with pytest.raises(InvalidInputError, match=message):
        robot_from_dict(_bad(doc, **change))


def test_bad_joint_fields_name_the_joint() -> None:
    doc = robot_to_dict(robonaut_arm_truth())
    del doc["joints"][2]["alpha"]
    with pytest.raises(InvalidInputError, match=r"joints\[2\] lacks alpha"):
        robot_from_dict(doc)
    doc = robot_to_dict(robonaut_arm_truth())
    doc["joints"][4]["d"] = float("nan")
    with pytest.raises(InvalidInputError, match=r"joints\[4\]\.d must be finite"):
        robot_from_dict(doc)
    doc = robot_to_dict(robonaut_arm_truth())
    doc["joints"][1]["a"] = "0.3"
    with pytest.raises(InvalidInputError, match=r"joints\[1\]\.a must be a number"):
        robot_from_dict(doc)
    doc = robot_to_dict(robonaut_arm_truth())
    doc["joints"][0]["lower"], doc["joints"][0]["upper"] = 1.0, -1.0
    with pytest.raises(InvalidInputError, match=r"joints\[0\]: lower limit"):
        robot_from_dict(doc)


def test_named_types_check_joint_count_and_parameters() -> None:
    doc = robot_to_dict(rvm1_nominal())
    with pytest.raises(InvalidInputError, match="type rvm1 has 5 joints, the document lists 4"):
        robot_from_dict(_bad(doc, joints=doc["joints"][:4]))
    del doc["parameters"]["L2"]
    with pytest.raises(InvalidInputError, match="'parameters' lacks L2"):
        robot_from_dict(doc)
    doc = robot_to_dict(kiwifruit_arm_nominal())
    with pytest.raises(InvalidInputError, match="needs a 'parameters' object"):
        robot_from_dict(_bad(doc, parameters=None))


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="cannot read robot file .*missing.json"):
        read_robot(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(InvalidInputError, match="robot file .*broken.json is not valid JSON"):
        read_robot(broken)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"format": "calbench/robot@9"}))
    with pytest.raises(InvalidInputError, match="wrong.json: unsupported robot format version"):
        read_robot(wrong)
