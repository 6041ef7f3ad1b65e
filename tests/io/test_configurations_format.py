"""calbench/configurations@1: FORMATS.md's example, exact keys, and refused documents."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.io.configurations_format import (
    PredictedError,
    configuration_set,
    configurations_from_dict,
    configurations_to_dict,
    read_configurations,
    write_configurations,
)

EXAMPLE = """{
  "format": "calbench/configurations@1",
  "robot": "robonaut-a-right-arm",
  "joint_names": ["j1", "j2", "j3", "j4", "j5", "j6", "j7"],
  "configurations": [{"id": "c001", "joints": [0.1, -0.2, 0.3, 0.0, 0.5, -0.1, 0.2]}],
  "predicted": {"heldout_rms": 0.0078, "sigma": 0.01, "variant": "full"}
}"""


def test_the_formats_md_example_round_trips_exactly() -> None:
    doc = json.loads(EXAMPLE)
    configs = configurations_from_dict(doc)
    assert configs.predicted == PredictedError(0.0078, 0.01, "full")
    np.testing.assert_array_equal(configs.joints, [[0.1, -0.2, 0.3, 0.0, 0.5, -0.1, 0.2]])
    assert configurations_to_dict(configs) == doc


def test_written_file_reads_back_and_predicted_is_optional(tmp_path: Path) -> None:
    q = np.random.default_rng(0).uniform(-1, 1, (3, 2))
    path = tmp_path / "c.json"
    write_configurations(path, configuration_set("arm", ("a", "b"), q))
    doc = json.loads(path.read_text())
    assert set(doc) == {"format", "robot", "joint_names", "configurations"}
    back = read_configurations(path)
    assert back.ids == ("c001", "c002", "c003") and back.predicted is None
    np.testing.assert_array_equal(back.joints, q)


@pytest.mark.parametrize(("change", "match"), [
    (lambda d: d["configurations"][0].update(joints=[0.1]), "'c001'.*7 values"),
    (lambda d: d["configurations"].append(dict(d["configurations"][0])), "appears twice"),
    (lambda d: d.update(format="calbench/configurations@2"), "unsupported"),
    (lambda d: d["configurations"][0]["joints"].__setitem__(2, "x"), "finite number"),
    (lambda d: d["predicted"].update(variant="daily"), "predicted"),
])
def test_bad_documents_are_refused_naming_what_is_wrong(change, match: str) -> None:
    doc = json.loads(EXAMPLE)
    change(doc)
    with pytest.raises(InvalidInputError, match=match):
        configurations_from_dict(doc)
