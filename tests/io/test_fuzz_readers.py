"""Every reader of io/ fuzzed (issue 15): documents generated from the JSON Schemas
(bad_input.from_schema) and valid documents broken (keys removed, values replaced by the wrong
type, NaN, infinities, huge, negative and zero numbers, integers beyond a float, wrong nesting,
other format versions, truncated JSON text) are fed to each reader; the only outcomes allowed
are a result or calbench's InvalidInputError with a message. Derandomised, a fixed number of
examples per reader, no example database: the same cases every run (tests/cli/test_fuzz_cli.py
feeds them to the commands)."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bad_input import EXAMPLE_KINDS, broken_document, broken_text, from_schema
from calbench.errors import InvalidInputError
from calbench.io.camera_format import camera_from_dict, read_camera
from calbench.io.configurations_format import configurations_from_dict, read_configurations
from calbench.io.kinematic_format import (
    dataset_from_dict,
    read_kinematic_dataset,
    read_kinematic_result,
    result_from_dict,
)
from calbench.io.pose_streams_format import read_pose_csv, read_transform_pairs
from calbench.io.robot_format import read_robot, robot_from_dict
from calbench.io.schemas import schema_for
from calbench.io.stereo_format import read_stereo, stereo_from_dict
from calbench.io.verification_format import polar_table_from_dict

FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=60,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

FROM_DICT: dict[str, Callable[[Any], Any]] = {
    "robot": robot_from_dict, "kinematic-dataset": dataset_from_dict,
    "kinematic-result": result_from_dict, "camera": camera_from_dict,
    "stereo": stereo_from_dict, "configurations": configurations_from_dict,
}
READ_FILE: dict[str, Callable[[Path], Any]] = {
    "robot": read_robot, "kinematic-dataset": read_kinematic_dataset,
    "kinematic-result": read_kinematic_result, "camera": read_camera, "stereo": read_stereo,
    "configurations": read_configurations,
}


# generated cases by outcome, printed at the end of the module (pytest -s): how much each
# generator reaches past the readers' first checks
OUTCOMES: Counter[str] = Counter()


@pytest.fixture(scope="module", autouse=True)
def _tally() -> Iterator[None]:
    yield
    if OUTCOMES:
        print(f"\nfuzzed readers: {sum(OUTCOMES.values())} generated cases, "
              f"{OUTCOMES['ok']} read, {OUTCOMES['refused']} refused with an input error")


def only_input_errors(read: Callable[[], Any]) -> str:
    """Run a reader: a result ("ok") or an InvalidInputError with a message ("refused"); any
    other exception fails the test (hypothesis shrinks it to the smallest document)."""
    try:
        read()
    except InvalidInputError as exc:
        assert str(exc).strip(), "an InvalidInputError without a message"
        OUTCOMES["refused"] += 1
        return "refused"
    OUTCOMES["ok"] += 1
    return "ok"


@pytest.mark.parametrize("kind", EXAMPLE_KINDS)
@FUZZ
@given(data=st.data())
def test_broken_documents_give_a_result_or_an_input_error(kind: str, data: st.DataObject) -> None:
    doc = data.draw(broken_document(kind))
    only_input_errors(lambda: FROM_DICT[kind](doc))


@pytest.mark.parametrize("kind", EXAMPLE_KINDS)
@settings(FUZZ, max_examples=30)
@given(data=st.data())
def test_broken_files_give_a_result_or_an_input_error_naming_the_file(
    kind: str, data: st.DataObject, tmp_path_factory: pytest.TempPathFactory
) -> None:
    text = data.draw(broken_text(kind))
    path = tmp_path_factory.mktemp("fuzz") / f"{kind}.json"
    path.write_bytes(text)
    try:
        READ_FILE[kind](path)
    except InvalidInputError as exc:
        assert str(path) in str(exc)
        OUTCOMES["refused"] += 1
    else:
        OUTCOMES["ok"] += 1


SCHEMA_OF = {"robot": "calbench/robot@1", "kinematic-dataset": "calbench/kinematic-dataset@1",
             "kinematic-result": "calbench/kinematic-result@1", "camera": "calbench/camera@1",
             "stereo": "calbench/stereo@1", "configurations": "calbench/configurations@1"}


@pytest.mark.parametrize("kind", EXAMPLE_KINDS)
@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_documents_generated_from_the_schema_give_a_result_or_an_input_error(
    kind: str, data: st.DataObject
) -> None:
    doc = data.draw(from_schema(schema_for(SCHEMA_OF[kind])))
    only_input_errors(lambda: FROM_DICT[kind](doc))


ROWS = ("r_mm", "theta_deg", "z_mm")
TABLE = {row: {"mean": 1.0, "max": 2.0, "range": 1.5} for row in ROWS} | {"n": 12}


@FUZZ
@given(data=st.data())
def test_broken_verification_tables_give_a_result_or_an_input_error(data: st.DataObject) -> None:
    from bad_input import mutate

    doc = data.draw(mutate(json.loads(json.dumps(TABLE))))
    only_input_errors(lambda: polar_table_from_dict(doc))


POSE_ROWS = "\n".join(f"{0.1 * k:.1f} 0.1 0.2 0.3 0 0 0 1" for k in range(6)) + "\n"


@settings(FUZZ, max_examples=80)
@given(cut=st.integers(0, len(POSE_ROWS)), at=st.integers(0, len(POSE_ROWS)),
       junk=st.sampled_from(["", "nan", "inf", "-1e400", "1e300", "x", ",", "0 0 0 0 0 0 0 0",
                             "\x00", "\ufeff", "9" * 400]))
def test_broken_pose_streams_give_a_result_or_an_input_error(
    cut: int, junk: str, at: int, tmp_path_factory: pytest.TempPathFactory
) -> None:
    text = POSE_ROWS[:at] + junk + POSE_ROWS[at:cut] if at <= cut else POSE_ROWS[:cut] + junk
    path = tmp_path_factory.mktemp("poses") / "robot.csv"
    path.write_text(text, encoding="utf-8")
    only_input_errors(lambda: read_pose_csv(path))


def _pairs_yaml(path: Path) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("frameCount", 3)
    for i in range(3):
        fs.write(f"T1_{i}", np.eye(4))
        fs.write(f"T2_{i}", np.eye(4))
    fs.release()


@settings(FUZZ, max_examples=60)
@given(data=st.data())
def test_broken_transform_pairs_give_a_result_or_an_input_error(
    data: st.DataObject, tmp_path_factory: pytest.TempPathFactory
) -> None:
    path = tmp_path_factory.mktemp("pairs") / "pairs.yml"
    _pairs_yaml(path)
    text = path.read_text()
    start = data.draw(st.integers(0, len(text)), label="start")
    end = data.draw(st.integers(start, len(text)), label="end")
    junk = data.draw(st.sampled_from(["", "nan", ".inf", "-1e400", "2.", "[", "]", ":", "x",
                                      "frameCount: 99\n", "!!opencv-matrix"]), label="junk")
    path.write_text(text[:start] + junk + text[end:])
    only_input_errors(lambda: read_transform_pairs(path))


# --- what the fuzz found, kept as plain regression tests ---------------------------------------

def test_found_a_robot_type_that_is_not_a_name() -> None:
    """TypeError (unhashable list) before: "type": ["dh"]."""
    from bad_input import example

    doc = example("robot")
    doc["type"] = ["dh"]
    with pytest.raises(InvalidInputError, match="'type' must be a name"):
        robot_from_dict(doc)


@pytest.mark.parametrize("junk", ["nan", "[", "frameCount: 99\n"])
def test_found_malformed_transform_pairs_that_crashed_opencvs_parser(
    tmp_path: Path, junk: str
) -> None:
    """cv2.FileStorage raised SystemError, or aborted the process, on these; the file is now
    read without OpenCV's parser."""
    path = tmp_path / "pairs.yml"
    _pairs_yaml(path)
    path.write_text(junk + path.read_text())
    with pytest.raises(InvalidInputError, match="pairs.yml"):
        read_transform_pairs(path)


def _encoded(suffix: str) -> bytes:
    image = np.zeros((48, 64, 3), np.uint8)
    image[::8, ::8] = 255
    ok, data = cv2.imencode(suffix, image)
    assert ok
    return data.tobytes()


ENCODED = {".png": _encoded(".png"), ".jpg": _encoded(".jpg"), ".bmp": _encoded(".bmp")}


@settings(FUZZ, max_examples=120)
@given(suffix=st.sampled_from(sorted(ENCODED)), data=st.data())
def test_corrupted_image_bytes_decode_or_give_an_input_error(
    suffix: str, data: st.DataObject
) -> None:
    """Bytes overwritten (the IHDR/SOF/BMP sizes among them), cut short, or doubled: decoded
    within the limit, or refused naming the upload; never a cv2.error or a huge allocation."""
    from calbench.io.images import decode_image

    raw = ENCODED[suffix]
    at = data.draw(st.integers(0, len(raw) - 1), label="at")
    value = data.draw(st.binary(min_size=1, max_size=6), label="value")
    cut = data.draw(st.integers(1, 2 * len(raw)), label="cut")
    broken = ((raw[:at] + value + raw[at + len(value):]) * 2)[:cut]
    only_input_errors(lambda: decode_image(broken, f"upload{suffix}", max_pixels=10_000))
