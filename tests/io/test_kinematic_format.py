"""calbench/kinematic-dataset@1 and kinematic-result@1: round trips and clear errors."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.io.kinematic_format import (
    dataset_from_dict,
    dataset_to_dict,
    read_kinematic_dataset,
    read_kinematic_result,
    result_from_dict,
    result_to_dict,
    write_json,
)
from calbench.robot.presets import (
    robonaut_arm_nominal,
    robonaut_arm_truth,
    robonaut_neck_nominal,
    robonaut_neck_truth,
)
from calbench.solve.kinematic import calibrate, evaluate
from calbench.solve.kinematic_model import synthetic_dataset
from shared_data import SHARED_DATA

ROSI = SHARED_DATA / "rosi-kinematic-2axis-positioner/calbench_kinematic_dataset.json"


@pytest.fixture(scope="module")
def doc(shared_data) -> dict:
    return json.loads(ROSI.read_text())


@pytest.mark.usefixtures("shared_data")
def test_the_real_positioner_file_loads_all_205_samples() -> None:
    data = read_kinematic_dataset(ROSI)
    assert data.n_samples == 205
    assert data.robot.joint_names == ("j1", "j2")
    assert data.ids[0] == "1593701755"
    assert data.T_m_b[1, 3] == pytest.approx(-0.7)


def test_dataset_round_trip_keeps_samples_weights_and_camera_chain() -> None:
    rng = np.random.default_rng(0)
    arm, neck = robonaut_arm_nominal(), robonaut_neck_nominal()
    data = synthetic_dataset(robonaut_arm_truth(), arm, rng.uniform(arm.lower, arm.upper, (5, 7)),
                             sigma=0.001, rng=rng, camera_truth=robonaut_neck_truth(),
                             camera_nominal=neck,
                             camera_joints=rng.uniform(neck.lower, neck.upper, (5, 3)))
    d = json.loads(json.dumps(dataset_to_dict(data)))
    d["samples"][2]["weight"] = 0.25
    back = dataset_from_dict(d)
    np.testing.assert_array_equal(back.joints, data.joints)
    np.testing.assert_array_equal(back.points, data.points)
    np.testing.assert_array_equal(back.camera_joints, data.camera_joints)
    assert back.weights.tolist() == [1, 1, 0.25, 1, 1]
    assert back.camera_chain == data.camera_chain
    assert back.robot == data.robot


@pytest.mark.usefixtures("shared_data")
def test_result_round_trip_predicts_the_same_points(tmp_path: Path) -> None:
    data = read_kinematic_dataset(ROSI)
    result = calibrate(data, "full")
    path = tmp_path / "result.json"
    write_json(path, result_to_dict(result))
    d = json.loads(path.read_text())
    assert d["format"] == "calbench/kinematic-result@1"
    assert {"variant", "robot", "T_measurement_base", "fit", "parameters", "unidentifiable",
            "solve_seconds"} <= d.keys()
    assert d["fit"]["n"] == 205 and d["robot"]["format"] == "calbench/robot@1"
    back = read_kinematic_result(path)
    assert back.unidentifiable == result.unidentifiable
    assert back.parameters == result.parameters
    np.testing.assert_allclose(evaluate(back, data).residuals, result.evaluation.residuals,
                               atol=1e-12)


@pytest.mark.parametrize("fmt", ["calbench/kinematic-dataset@2", "calbench/robot@1", None])
def test_unknown_format_or_version_is_named(doc, fmt) -> None:
    d = copy.deepcopy(doc)
    d["format"] = fmt
    with pytest.raises(InvalidInputError, match=re.escape(repr(fmt))):
        dataset_from_dict(d)


def test_unknown_result_version_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="'calbench/kinematic-result@7'"):
        result_from_dict({"format": "calbench/kinematic-result@7"})


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("joints", [0.1, float("nan")], "sample '1593701808': joints contains nan"),
        ("joints", [0.1, 0.2, 0.3], "sample '1593701808': joints must have 2 values, got 3"),
        ("point", [0.1, None, 0.3], "sample '1593701808': point contains None"),
        ("weight", -1.0, "sample '1593701808': weight must be positive"),
    ],
)
def test_bad_samples_are_named(doc, field, value, match) -> None:
    d = copy.deepcopy(doc)
    d["samples"][1][field] = value
    with pytest.raises(InvalidInputError, match=match):
        dataset_from_dict(d)


def test_unreadable_file_names_the_path(tmp_path: Path) -> None:
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    not_json = "kinematic dataset file .*broken.json is not valid JSON"
    with pytest.raises(InvalidInputError, match=not_json):
        read_kinematic_dataset(bad)
    missing = "cannot read kinematic dataset file .*missing.json"
    with pytest.raises(InvalidInputError, match=missing):
        read_kinematic_dataset(tmp_path / "missing.json")


def test_duplicate_sample_ids_are_refused(doc) -> None:
    d = copy.deepcopy(doc)
    d["samples"][3]["id"] = d["samples"][0]["id"]
    with pytest.raises(InvalidInputError, match="'1593701755' appears more than once"):
        dataset_from_dict(d)
