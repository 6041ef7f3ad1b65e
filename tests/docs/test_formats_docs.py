"""docs/formats.md against the code: the schemas in docs/schemas/ are the ones io/schemas.py
generates, every example on the page fits its schema and reads back through io/, and the
schemas refuse what the readers refuse."""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.io import schemas
from calbench.io.camera_format import camera_from_dict, camera_to_dict
from calbench.io.configurations_format import configurations_from_dict
from calbench.io.kinematic_format import dataset_from_dict, dataset_to_dict, result_from_dict
from calbench.io.robot_format import robot_from_dict, robot_to_dict
from calbench.io.stereo_format import stereo_from_dict, stereo_to_dict

ROOT = Path(__file__).resolve().parents[2]
FORMATS_MD = ROOT / "docs" / "formats.md"
SCHEMA_DIR = ROOT / "docs" / "schemas"

READERS: dict[str, Callable[[Any], Any]] = {
    "calbench/robot@1": robot_from_dict,
    "calbench/camera@1": camera_from_dict,
    "calbench/stereo@1": stereo_from_dict,
    "calbench/kinematic-dataset@1": dataset_from_dict,
    "calbench/kinematic-result@1": result_from_dict,
    "calbench/configurations@1": configurations_from_dict,
}
# formats that no io reader reads (the simulator's truth is written above io, never read):
# their examples are checked against the schema only
SCHEMA_ONLY = {"calbench/sim-truth@1", "calbench/hand-eye@1"}
PLACEHOLDER = re.compile(r"(calbench/[a-z-]+@\d+)")


def json_blocks(path: Path) -> list[str]:
    return re.findall(r"```json\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


def examples() -> dict[str, list[dict[str, Any]]]:
    """The page's examples by format, in the order they appear."""
    out: dict[str, list[dict[str, Any]]] = {}
    for block in json_blocks(FORMATS_MD):
        doc = json.loads(block)
        out.setdefault(doc["format"], []).append(doc)
    return out


def fill(value: Any, docs: dict[str, list[dict[str, Any]]], n_joints: int | None = None) -> Any:
    """The document with each placeholder {"...": "calbench/K@N ..."} replaced by the page's
    first example of that format (filled in turn); a robot placeholder in a data set gets as
    many joints as its samples have."""
    if isinstance(value, list):
        return [fill(v, docs, n_joints) for v in value]
    if not isinstance(value, dict):
        return value
    if set(value) == {"..."}:
        name = PLACEHOLDER.match(value["..."])
        assert name, f"a placeholder must name a format: {value}"
        doc = fill(copy.deepcopy(docs[name.group(1)][0]), docs)
        if name.group(1) == "calbench/robot@1" and n_joints is not None:
            doc["joints"] = [dict(doc["joints"][0], name=f"j{k + 1}") for k in range(n_joints)]
        return doc
    if value.get("format") == "calbench/kinematic-dataset@1":
        n_joints = len(value["samples"][0]["joints"])
    return {k: fill(v, docs, n_joints) for k, v in value.items()}


def filled_examples() -> list[tuple[str, dict[str, Any]]]:
    docs = examples()
    return [(name, fill(doc, docs)) for name, group in docs.items() for doc in group]


def first_examples() -> dict[str, dict[str, Any]]:
    """The first (filled) example of each format."""
    out: dict[str, dict[str, Any]] = {}
    for name, doc in filled_examples():
        out.setdefault(name, doc)
    return out


def test_the_schema_files_are_the_generated_ones() -> None:
    assert schemas.stale(SCHEMA_DIR) == [], (
        "docs/schemas/ is out of date: run `.venv/bin/python -m calbench.io.schemas docs/schemas`"
    )
    assert sorted(p.name for p in SCHEMA_DIR.glob("*.json")) == sorted(
        schemas.file_name(n) for n in [*schemas.SCHEMAS, *schemas.API_SCHEMAS]
    )


@pytest.mark.parametrize("name", sorted([*schemas.SCHEMAS, *schemas.API_SCHEMAS]))
def test_each_schema_is_a_valid_draft_2020_12_schema(name: str) -> None:
    jsonschema.Draft202012Validator.check_schema(schemas.schema_for(name))


def test_every_format_has_an_example_and_a_linked_schema() -> None:
    docs = examples()
    text = FORMATS_MD.read_text(encoding="utf-8")
    assert set(docs) == set(schemas.SCHEMAS)
    for name in schemas.SCHEMAS:
        assert f"(schemas/{schemas.file_name(name)})" in text, f"no link to {name}'s schema"
    assert set(READERS) | SCHEMA_ONLY == set(schemas.SCHEMAS)


@pytest.mark.parametrize(("name", "doc"), filled_examples(), ids=lambda x: str(x)[:40])
def test_each_example_fits_its_schema_and_reads_back(name: str, doc: dict[str, Any]) -> None:
    schemas.validate(doc)
    if name in READERS:
        READERS[name](doc)


def test_the_scheduler_api_s_calibration_example_fits_its_schema() -> None:
    page = ROOT / "docs" / "scheduler-api.md"
    docs = examples()
    answers = [json.loads(b) for b in json_blocks(page)]
    calibration = next(a for a in answers if isinstance(a, dict) and "module_id" in a)
    filled = fill(calibration, docs)
    schemas.validate(filled, "published-calibration@1")
    stereo_from_dict(filled["stereo"])
    robot_from_dict(filled["robot"])
    link = f"(schemas/{schemas.file_name('published-calibration@1')})"
    assert link in page.read_text(encoding="utf-8")
    del filled["T_b_w"]
    with pytest.raises(InvalidInputError, match="T_b_w"):
        schemas.validate(filled, "published-calibration@1")


def test_what_calbench_writes_fits_the_schemas() -> None:
    docs = first_examples()
    camera = camera_from_dict(docs["calbench/camera@1"])
    robot = robot_from_dict(docs["calbench/robot@1"])
    rig = stereo_from_dict(docs["calbench/stereo@1"])
    data = dataset_from_dict(docs["calbench/kinematic-dataset@1"])
    for doc in (camera_to_dict(camera), robot_to_dict(robot), stereo_to_dict(rig),
                dataset_to_dict(data)):  # fmt: skip
        schemas.validate(doc)


def test_sim_truth_as_written_fits_its_schema() -> None:
    from calbench.hardware.sim import build_modules
    from calbench.hardware.sim.truth_format import truth_to_dict

    for preset in ("kiwifruit", "robonaut", "rvm1"):
        module = build_modules(preset, 0, speed_factor=1e6)["m1"]
        schemas.validate(truth_to_dict(module.truth()))


def test_hand_eye_as_written_fits_its_schema() -> None:
    from calbench.geometry.se3 import compose, from_rotvec_t, invert
    from calbench.io.handeye_run_format import hand_eye_run_to_dict
    from calbench.solve.handeye_run import PosePairs, run_hand_eye

    rng = np.random.default_rng(0)
    X = from_rotvec_t([0.1, -0.2, 0.05], [0.03, -0.02, 0.08])
    Z = from_rotvec_t([0.0, 0.0, 0.3], [0.6, 0.1, -0.2])
    T_b_t = np.array([from_rotvec_t(rng.normal(0, 0.5, 3), rng.normal(0, 0.2, 3))
                      for _ in range(12)])  # fmt: skip
    T_c_g = np.array([compose(invert(X), invert(T), Z,
                              from_rotvec_t(rng.normal(0, 1e-3, 3), rng.normal(0, 5e-4, 3)))
                      for T in T_b_t])  # fmt: skip
    for setup in ("eye_in_hand", "eye_to_hand"):
        run = run_hand_eye(PosePairs(T_b_t, T_c_g, np.arange(12), None), setup=setup)
        schemas.validate(hand_eye_run_to_dict(run))


@pytest.mark.parametrize(
    ("name", "change", "message"),
    [
        ("calbench/camera@1", lambda d: d.update(K=[[1, 0], [0, 1]]), "K"),
        ("calbench/camera@1", lambda d: d.update(format="calbench/camera@2"), "format"),
        ("calbench/robot@1", lambda d: d.update(convention="other"), "convention"),
        ("calbench/robot@1", lambda d: d["joints"][0].pop("alpha"), "joints"),
        ("calbench/kinematic-result@1", lambda d: d.update(variant="daily"), "variant"),
        ("calbench/kinematic-dataset@1", lambda d: d.update(samples=[]), "samples"),
    ],
)
def test_schemas_refuse_what_the_readers_refuse(
    name: str, change: Callable[[dict[str, Any]], Any], message: str
) -> None:
    doc = copy.deepcopy(first_examples()[name])
    change(doc)
    with pytest.raises(InvalidInputError):
        READERS[name](doc)
    with pytest.raises(InvalidInputError, match=message):
        if doc["format"] not in schemas.SCHEMAS:
            raise InvalidInputError("format")
        schemas.validate(doc)


def test_a_named_arm_type_needs_its_parameters() -> None:
    kiwi = examples()["calbench/robot@1"][1]
    schemas.validate(kiwi)
    del kiwi["parameters"]["l1"]
    with pytest.raises(InvalidInputError, match="l1"):
        schemas.validate(kiwi)


def test_the_generator_writes_and_checks(tmp_path: Path) -> None:
    assert schemas.main([str(tmp_path)]) == 0
    assert schemas.main(["--check", str(tmp_path)]) == 0
    (tmp_path / "camera-1.schema.json").write_text("{}\n")
    assert schemas.main(["--check", str(tmp_path)]) == 1
