"""FORMATS.md's documents as a contract: its own examples are read, the keys written are exactly
its keys (plus the documented extras), unknown formats and versions are refused, unknown keys
ignored, and no writer ever leaves an existing file half-written."""

from __future__ import annotations

import copy
import errno
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from calbench.errors import InvalidInputError, SolverError, StorageError
from calbench.geometry.se3 import from_rotvec_t
from calbench.io import _document
from calbench.io.camera_format import (
    camera_from_dict,
    camera_to_dict,
    export_opencv_yaml,
    export_ros_camera_info,
    read_camera,
    write_camera,
)
from calbench.io.kinematic_format import (
    dataset_from_dict,
    dataset_to_dict,
    read_kinematic_dataset,
    read_kinematic_result,
    result_from_dict,
    result_to_dict,
    write_json,
)
from calbench.io.robot_format import read_robot, robot_from_dict, robot_to_dict, write_robot
from calbench.io.stereo_format import (
    export_stereo_opencv_yaml,
    read_stereo,
    stereo_from_dict,
    stereo_to_dict,
    write_stereo,
)
from calbench.robot.dh import DHChain
from calbench.solve.kinematic import calibrate
from calbench.vision.stereo import StereoRig
from shared_data import SHARED_DATA

ROSI = SHARED_DATA / "rosi-kinematic-2axis-positioner/calbench_kinematic_dataset.json"

# FORMATS.md's examples, verbatim
ROBOT_EXAMPLE = """{
  "format": "calbench/robot@1",
  "name": "robonaut-a-right-arm",
  "type": "dh",
  "convention": "modified",
  "joints": [
    {"name": "shoulder_roll", "theta_offset": 0.0, "d": 0.3048, "a": -0.0635, "alpha": -1.5708,
     "lower": -3.1416, "upper": 3.1416}
  ],
  "tool": [0.0, 0.0, 0.10]
}"""
CAMERA_EXAMPLE = """{
  "format": "calbench/camera@1",
  "image_size": [1920, 1200],
  "K": [[1400.0, 0, 960.0], [0, 1400.0, 600.0], [0, 0, 1]],
  "dist": [-0.25, 0.1, 0.001, -0.0005, 0.0],
  "rms_px": 0.21,
  "views_used": 48,
  "views_rejected": [{"image": "img_07.png", "reason": "board not found"}],
  "std": {"fx": 0.4, "fy": 0.4, "cx": 0.3, "cy": 0.3, "dist": [0.001, 0.002, 0.0001, 0.0001, 0.0]}
}"""

CAMERA_KEYS = {"format", "image_size", "K", "dist", "rms_px", "views_used", "views_rejected", "std"}
STEREO_KEYS = {"format", "left", "right", "T_r_l", "F", "E", "rms_px", "epipolar_rms_px"}
STEREO_EXTRAS = {"baseline_m", "triangulation_rms_m", "views_used", "views_rejected", "std"}
DH_KEYS = {"format", "name", "type", "convention", "joints", "tool"}
DH_JOINT_KEYS = {"name", "theta_offset", "d", "a", "alpha", "lower", "upper"}
DATASET_KEYS = {"format", "robot", "measurement_frame", "T_measurement_base", "samples"}
RESULT_KEYS = {"format", "variant", "robot", "T_measurement_base", "fit", "parameters",
               "unidentifiable", "solve_seconds"}  # fmt: skip
RESULT_EXTRAS = {"method", "loss", "down_weighted", "camera_chain", "samples"}


def minimal_stereo() -> dict[str, Any]:
    """A hand-written stereo@1 document of FORMATS.md's keys only (its example cameras)."""
    T = from_rotvec_t([0.0, 0.01, 0.0], [-0.12, 0.0, 0.0])
    return {"format": "calbench/stereo@1", "left": json.loads(CAMERA_EXAMPLE),
            "right": json.loads(CAMERA_EXAMPLE), "T_r_l": T.tolist(),
            "F": np.eye(3).tolist(), "E": np.eye(3).tolist(),
            "rms_px": 0.3, "epipolar_rms_px": 0.2}  # fmt: skip


def minimal_dataset() -> dict[str, Any]:
    """FORMATS.md's dataset example with its example robot (one joint) in the robot slot and
    without the optional T_measurement_base."""
    return {"format": "calbench/kinematic-dataset@1", "robot": json.loads(ROBOT_EXAMPLE),
            "measurement_frame": "camera",
            "samples": [{"id": "c001", "joints": [0.1], "point": [0.41, -0.05, 0.88]}]}  # fmt: skip


def minimal_result() -> dict[str, Any]:
    """FORMATS.md's result example completed: its example robot, a 4x4 T_measurement_base."""
    return {"format": "calbench/kinematic-result@1", "variant": "full",
            "robot": json.loads(ROBOT_EXAMPLE), "T_measurement_base": np.eye(4).tolist(),
            "fit": {"rms": 0.004, "mean": 0.0035, "max": 0.011, "n": 67},
            "parameters": [{"name": "joints[2].d", "nominal": 0.3683, "estimate": 0.35498,
                            "std": 0.0004}],
            "unidentifiable": ["joints[0].d"]}  # fmt: skip


MINIMAL: dict[str, Callable[[], dict[str, Any]]] = {
    "robot": lambda: json.loads(ROBOT_EXAMPLE),
    "camera": lambda: json.loads(CAMERA_EXAMPLE),
    "stereo": minimal_stereo,
    "kinematic-dataset": minimal_dataset,
    "kinematic-result": minimal_result,
}
FROM_DICT: dict[str, Callable[[Any], Any]] = {
    "robot": robot_from_dict,
    "camera": camera_from_dict,
    "stereo": stereo_from_dict,
    "kinematic-dataset": dataset_from_dict,
    "kinematic-result": result_from_dict,
}
READ_FILE: dict[str, Callable[[Path], Any]] = {
    "robot": read_robot,
    "camera": read_camera,
    "stereo": read_stereo,
    "kinematic-dataset": read_kinematic_dataset,
    "kinematic-result": read_kinematic_result,
}


def test_the_formats_md_examples_read_with_their_values() -> None:
    robot = robot_from_dict(json.loads(ROBOT_EXAMPLE))
    assert isinstance(robot, DHChain) and robot.convention == "modified"
    j = robot.joints[0]
    assert (j.name, j.d, j.a, j.alpha, j.lower, j.upper) == (
        "shoulder_roll", 0.3048, -0.0635, -1.5708, -3.1416, 3.1416)  # fmt: skip
    np.testing.assert_array_equal(robot.tool, [0.0, 0.0, 0.10])
    camera = camera_from_dict(json.loads(CAMERA_EXAMPLE))
    assert camera.image_size == (1920, 1200) and camera.K[0, 2] == 960.0
    np.testing.assert_array_equal(camera.dist, [-0.25, 0.1, 0.001, -0.0005, 0.0])
    rig = stereo_from_dict(minimal_stereo())
    assert rig.rms_px == 0.3 and rig.epipolar_rms_px == 0.2
    data = dataset_from_dict(minimal_dataset())
    np.testing.assert_array_equal(data.T_m_b, np.eye(4))  # absent: identity
    np.testing.assert_array_equal(data.weights, [1.0])  # absent: 1
    assert data.ids == ("c001",) and data.camera_chain is None
    result = result_from_dict(minimal_result())
    assert result.fit.n == 67 and result.parameters[0].estimate == 0.35498
    assert result.unidentifiable == ("joints[0].d",)


@pytest.mark.parametrize("kind", list(MINIMAL))
def test_unknown_extra_keys_are_ignored_at_every_level(kind: str) -> None:
    plain, extra = MINIMAL[kind](), MINIMAL[kind]()

    def decorate(d: Any) -> None:
        if isinstance(d, dict):
            for v in list(d.values()):
                decorate(v)
            d["x_vendor_note"] = {"anything": [1, 2]}
        elif isinstance(d, list):
            for v in d:
                decorate(v)

    decorate(extra)
    a, b = FROM_DICT[kind](plain), FROM_DICT[kind](extra)
    assert repr(a) == repr(b)


@pytest.mark.parametrize("kind", list(MINIMAL))
@pytest.mark.parametrize(
    ("fmt", "message"),
    [
        ("@2", r"unsupported .* version .*@2.* reads .*@1"),
        ("calbench/something-else@1", r"not a calbench/.*@1 document"),
        (None, r"no \"format\" key"),
    ],
)
def test_unknown_format_or_version_is_refused_naming_the_file(
    kind: str, fmt: str | None, message: str, tmp_path: Path
) -> None:
    doc = MINIMAL[kind]()
    if fmt is None:
        del doc["format"]
    else:
        doc["format"] = doc["format"].replace("@1", fmt) if fmt == "@2" else fmt
    with pytest.raises(InvalidInputError, match=message):
        FROM_DICT[kind](doc)
    path = tmp_path / f"{kind}.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InvalidInputError, match=rf"^{path}: .*{message}"):
        READ_FILE[kind](path)


def test_camera_joints_without_a_camera_chain_are_refused() -> None:
    doc = minimal_dataset()
    doc["samples"][0]["camera_joints"] = [0.1, 0.2]
    with pytest.raises(InvalidInputError, match=r"'c001'.*camera_joints.*no 'camera_chain'"):
        dataset_from_dict(doc)


def test_a_result_of_an_unknown_variant_or_without_fit_is_refused() -> None:
    doc = minimal_result()
    doc["variant"] = "daily"
    with pytest.raises(InvalidInputError, match=r"unknown variant 'daily'.*full, offsets"):
        result_from_dict(doc)
    doc = minimal_result()
    del doc["fit"]
    with pytest.raises(InvalidInputError, match=r"has no 'fit'"):
        result_from_dict(doc)


def _is_rows(value: Any, rows: int, cols: int) -> bool:
    return (isinstance(value, list) and len(value) == rows
            and all(isinstance(r, list) and len(r) == cols for r in value))  # fmt: skip


def test_written_robot_and_camera_keys_are_exactly_formats_md() -> None:
    robot_doc = robot_to_dict(robot_from_dict(json.loads(ROBOT_EXAMPLE)))
    assert set(robot_doc) == DH_KEYS and set(robot_doc["joints"][0]) == DH_JOINT_KEYS
    assert robot_doc == json.loads(ROBOT_EXAMPLE)  # the round trip is exact
    cam_doc = camera_to_dict(camera_from_dict(json.loads(CAMERA_EXAMPLE)))
    assert set(cam_doc) == CAMERA_KEYS - {"rms_px", "views_used", "views_rejected", "std"}
    assert _is_rows(cam_doc["K"], 3, 3)


def test_written_stereo_keys_are_formats_md_plus_the_documented_extras(tmp_path: Path) -> None:
    rig = stereo_from_dict(minimal_stereo())
    doc = stereo_to_dict(rig, left=minimal_stereo()["left"], right=minimal_stereo()["right"])
    assert STEREO_KEYS <= set(doc) <= STEREO_KEYS | STEREO_EXTRAS
    assert set(doc["left"]) == set(doc["right"]) == CAMERA_KEYS
    assert _is_rows(doc["T_r_l"], 4, 4) and _is_rows(doc["F"], 3, 3) and _is_rows(doc["E"], 3, 3)
    write_stereo(tmp_path / "s.json", doc)
    back = read_stereo(tmp_path / "s.json")
    np.testing.assert_allclose(back.T_r_l, rig.T_r_l, atol=1e-15)
    assert (back.rms_px, back.epipolar_rms_px) == (0.3, 0.2)


@pytest.mark.usefixtures("shared_data")
def test_written_dataset_and_result_keys_are_formats_md_plus_the_documented_extras(
    tmp_path: Path,
) -> None:
    data = read_kinematic_dataset(ROSI)
    doc = dataset_to_dict(data)
    assert set(doc) == DATASET_KEYS and _is_rows(doc["T_measurement_base"], 4, 4)
    assert all(set(s) <= {"id", "joints", "point", "weight", "camera_joints"}
               and {"id", "joints", "point"} <= set(s) for s in doc["samples"])  # fmt: skip
    result = calibrate(data, "full")
    rdoc = result_to_dict(result)
    assert RESULT_KEYS <= set(rdoc) <= RESULT_KEYS | RESULT_EXTRAS
    assert set(rdoc["fit"]) == {"rms", "mean", "max", "n"} and isinstance(rdoc["fit"]["n"], int)
    assert all(set(p) == {"name", "nominal", "estimate", "std"} for p in rdoc["parameters"])
    write_json(tmp_path / "r.json", rdoc)
    back = read_kinematic_result(tmp_path / "r.json")
    np.testing.assert_array_equal(back.T_m_b, result.T_m_b)
    assert back.fit == result.fit and back.parameters == result.parameters


# ---- nothing stored is lost: every writer goes through a temporary file and os.replace ----

def _writers(tmp_path: Path) -> dict[str, tuple[Path, Callable[[], None]]]:
    camera = camera_from_dict(json.loads(CAMERA_EXAMPLE))
    rig = StereoRig(camera, camera, from_rotvec_t([0, 0, 0], [-0.1, 0, 0]))
    robot = robot_from_dict(json.loads(ROBOT_EXAMPLE))
    p = {k: tmp_path / f"{k}.{'yaml' if 'yaml' in k else 'json'}"
         for k in ("camera", "stereo", "robot", "result", "opencv-yaml", "ros-yaml",
                   "stereo-yaml")}  # fmt: skip
    return {
        "camera": (p["camera"], lambda: write_camera(p["camera"], json.loads(CAMERA_EXAMPLE))),
        "stereo": (p["stereo"], lambda: write_stereo(p["stereo"], stereo_to_dict(rig))),
        "robot": (p["robot"], lambda: write_robot(p["robot"], robot)),
        "result": (p["result"], lambda: write_json(p["result"], minimal_result())),
        "opencv-yaml": (p["opencv-yaml"], lambda: export_opencv_yaml(p["opencv-yaml"], camera)),
        "ros-yaml": (p["ros-yaml"], lambda: export_ros_camera_info(p["ros-yaml"], camera)),
        "stereo-yaml": (p["stereo-yaml"], lambda: export_stereo_opencv_yaml(p["stereo-yaml"], rig)),
    }


WRITERS = ["camera", "stereo", "robot", "result", "opencv-yaml", "ros-yaml", "stereo-yaml"]


@pytest.mark.parametrize("name", WRITERS)
def test_a_failing_replace_leaves_the_existing_file_and_no_temporary(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path, write = _writers(tmp_path)[name]
    path.write_bytes(b"the previous result\n")

    def no_replace(src: Any, dst: Any) -> None:
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(os, "replace", no_replace)
    with pytest.raises(StorageError, match=rf"cannot write {path}"):
        write()
    assert path.read_bytes() == b"the previous result\n"
    assert sorted(tmp_path.iterdir()) == [path]


@pytest.mark.parametrize("name", WRITERS)
def test_a_successful_write_replaces_the_file_keeping_its_mode(name: str, tmp_path: Path) -> None:
    path, write = _writers(tmp_path)[name]
    path.write_bytes(b"old")
    path.chmod(0o640)
    write()
    assert path.read_bytes() != b"old" and (path.stat().st_mode & 0o777) == 0o640
    assert sorted(tmp_path.iterdir()) == [path]
    path.unlink()
    write()  # a new file is rw-r--r--, not the temporary file's private rw-------
    assert path.stat().st_mode & 0o777 == 0o644


def test_a_disk_full_mid_write_leaves_the_existing_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "RESULT.json"
    path.write_text('{"format": "calbench/kinematic-result@1"}\n')
    before = path.read_bytes()

    def disk_full(fd: int) -> None:  # called after the bytes went to the temporary file
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(_document.os, "fsync", disk_full)
    with pytest.raises(StorageError, match=r"cannot write .*RESULT.json: No space left"):
        write_json(path, minimal_result())
    assert path.read_bytes() == before and sorted(tmp_path.iterdir()) == [path]


def test_a_failing_serialisation_leaves_the_existing_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "camera.json"
    path.write_text(CAMERA_EXAMPLE)

    def broken_dumps(*args: Any, **kwargs: Any) -> str:
        raise RuntimeError("simulated failure while serialising")

    monkeypatch.setattr(json, "dumps", broken_dumps)
    with pytest.raises(RuntimeError, match="simulated"):
        write_camera(path, json.loads(CAMERA_EXAMPLE))
    assert path.read_text() == CAMERA_EXAMPLE and sorted(tmp_path.iterdir()) == [path]


def test_nan_is_refused_as_not_json_before_anything_is_written(tmp_path: Path) -> None:
    path = tmp_path / "RESULT.json"
    path.write_text("{}\n")
    doc = copy.deepcopy(minimal_result())
    doc["fit"]["rms"] = float("nan")
    with pytest.raises(SolverError, match=r"RESULT.json.*NaN or infinite"):
        write_json(path, doc)
    assert path.read_text() == "{}\n" and sorted(tmp_path.iterdir()) == [path]


def test_writing_into_a_missing_directory_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "no-such-dir" / "camera.json"
    with pytest.raises(InvalidInputError, match=rf"cannot write {path}: No such file"):
        write_camera(path, json.loads(CAMERA_EXAMPLE))
