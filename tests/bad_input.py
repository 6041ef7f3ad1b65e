"""Hostile inputs shared by the io and command-line tests of issue 15."""

from __future__ import annotations

import copy
import functools
import json
import struct
import zlib
from typing import Any

import numpy as np
from hypothesis import strategies as st


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png_bomb(width: int = 60000, height: int = 60000) -> bytes:
    """A PNG whose IHDR claims width x height with a few bytes of data: decoding it would
    allocate width * height * 3 bytes (a decompression bomb)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 1000)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat)
            + _chunk(b"IEND", b""))


def rounded(doc: Any, digits: int = 5) -> Any:
    """The document with every float written to `digits` significant digits, as a hand-edited
    or exported file has them (a rounded rotation must still read as rigid)."""
    if isinstance(doc, dict):
        return {k: rounded(v, digits) for k, v in doc.items()}
    if isinstance(doc, list):
        return [rounded(v, digits) for v in doc]
    if isinstance(doc, float):
        return float(f"{doc:.{digits}g}")
    return doc


@functools.cache
def _examples() -> dict[str, dict[str, Any]]:
    from calbench.geometry.se3 import from_rotvec_t
    from calbench.io.camera_format import camera_to_dict
    from calbench.io.configurations_format import (
        PredictedError,
        configuration_set,
        configurations_to_dict,
    )
    from calbench.io.kinematic_format import dataset_to_dict, result_to_dict
    from calbench.io.robot_format import robot_to_dict
    from calbench.io.stereo_format import stereo_to_dict
    from calbench.robot.presets import robonaut_arm_nominal, robonaut_arm_truth
    from calbench.solve.kinematic import calibrate
    from calbench.solve.kinematic_model import synthetic_dataset
    from calbench.vision.camera import CameraModel
    from calbench.vision.stereo import StereoRig

    rng = np.random.default_rng(15)
    arm = robonaut_arm_nominal()
    T = from_rotvec_t([0.1, -0.2, 0.3], [0.5, -0.4, 0.2])
    data = synthetic_dataset(robonaut_arm_truth(), arm, rng.uniform(arm.lower, arm.upper, (40, 7)),
                             T_m_b=T, sigma=0.0005, rng=rng)
    dataset = dataset_to_dict(data)
    result = result_to_dict(calibrate(data, "offsets"))
    camera = camera_to_dict(CameraModel(np.array([[800.0, 0, 320], [0, 805.0, 240], [0, 0, 1]]),
                                        np.array([-0.1, 0.02, 0.001, -0.001, 0.0]), (640, 480)))
    right = camera_to_dict(CameraModel(np.array([[790.0, 0, 322], [0, 792.0, 238], [0, 0, 1]]),
                                       np.zeros(5), (640, 480)))
    stereo = stereo_to_dict(StereoRig(_camera(camera), _camera(right),
                                      from_rotvec_t([0.01, 0.02, -0.01], [-0.12, 0.001, 0.002]),
                                      rms_px=0.3, epipolar_rms_px=0.2))
    configurations = configurations_to_dict(configuration_set(
        arm.name, arm.joint_names, rng.uniform(arm.lower, arm.upper, (4, 7)),
        PredictedError(0.001, 0.0005, "full")))
    docs = {"robot": robot_to_dict(arm), "kinematic-dataset": dataset,
            "kinematic-result": result, "camera": camera, "stereo": stereo,
            "configurations": configurations}
    return json.loads(json.dumps(docs))


def _camera(doc: dict[str, Any]) -> Any:
    from calbench.io.camera_format import camera_from_dict

    return camera_from_dict(doc)


def example(kind: str) -> dict[str, Any]:
    """A valid document of `kind` (robot, kinematic-dataset, kinematic-result, camera, stereo,
    configurations), JSON-ready, a fresh copy each call."""
    return copy.deepcopy(_examples()[kind])


EXAMPLE_KINDS = ("robot", "kinematic-dataset", "kinematic-result", "camera", "stereo",
                 "configurations")


# --- broken documents for the fuzz tests ----------------------------------------------------

BAD_VALUES = st.one_of(
    st.none(), st.booleans(), st.text(max_size=4),
    st.sampled_from([0, -1, -1.0, 1e300, -1e300, 1e-320, 10**400, -(10**400), 2**63, 0.5]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**20), 10**20),
    st.just([]), st.just({}), st.lists(st.floats(allow_nan=True), max_size=5),
    st.lists(st.lists(st.integers(-3, 3), max_size=4), max_size=4),
    st.just({"format": "calbench/robot@1"}),
)


def _nodes(doc: Any, path: tuple = ()) -> list[tuple]:
    """The paths (keys and indices) of every node below the root of a JSON document."""
    out: list[tuple] = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(
        doc, list) else ()
    for key, value in items:
        out.append((*path, key))
        out.extend(_nodes(value, (*path, key)))
    return out


def _parent(doc: Any, path: tuple) -> Any:
    for key in path[:-1]:
        doc = doc[key]
    return doc


@st.composite
def mutate(draw: st.DrawFn, doc: Any, max_changes: int = 3) -> Any:
    """`doc` with 1..max_changes of: a key or element removed, a value replaced by a bad
    one (BAD_VALUES), wrapped in a list or an object, a list cut short or doubled, the format
    version changed."""
    for _ in range(draw(st.integers(1, max_changes))):
        nodes = _nodes(doc)
        if not nodes:
            break
        path = draw(st.sampled_from(nodes))
        parent, key = _parent(doc, path), path[-1]
        op = draw(st.sampled_from(["delete", "replace", "replace", "replace", "wrap", "nest",
                                   "shorten", "double", "version"]))
        value = parent[key]
        if op == "delete":
            del parent[key]
        elif op == "replace":
            parent[key] = draw(BAD_VALUES)
        elif op == "wrap":
            parent[key] = [value]
        elif op == "nest":
            parent[key] = {"value": value}
        elif op == "shorten" and isinstance(value, list):
            parent[key] = value[: draw(st.integers(0, max(len(value) - 1, 0)))]
        elif op == "double" and isinstance(value, list):
            parent[key] = value + value
        elif op == "version" and isinstance(doc, dict) and "format" in doc:
            doc["format"] = draw(st.sampled_from([
                str(doc["format"]).replace("@1", "@2"), str(doc["format"]).replace("@1", "@0"),
                "calbench/camera@1", "", None, 1]))
    return doc


def broken_document(kind: str) -> st.SearchStrategy[Any]:
    """A valid document of `kind` broken by `mutate`, or replaced whole by a bad value."""
    return st.one_of(st.deferred(lambda: mutate(example(kind))), BAD_VALUES)


@st.composite
def broken_text(draw: st.DrawFn, kind: str) -> bytes:
    """The JSON text of a broken document, or of a valid one truncated, or not UTF-8."""
    text = json.dumps(example(kind)).encode()
    how = draw(st.sampled_from(["truncated", "truncated", "broken", "latin-1", "empty"]))
    if how == "truncated":
        return text[: draw(st.integers(0, len(text) - 1))]
    if how == "latin-1":
        return text.replace(b'"format"', b'"f\xe9rmat"', 1)
    if how == "empty":
        return b""
    return json.dumps(draw(broken_document(kind))).encode()


# --- documents from the JSON Schemas (io/schemas.py) ------------------------------------------
# hypothesis-jsonschema 0.23 (the latest) fails on this hypothesis (it calls a removed internal,
# conjecture.utils.many); the schemas use a small subset of JSON Schema, generated here.

def _merge(base: dict[str, Any], branch: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in branch.items():
        if key == "properties":
            props = dict(out.get("properties", {}))
            for name, sub in value.items():
                props[name] = {**props.get(name, {}), **sub}
            out["properties"] = props
        elif key == "required":
            out["required"] = sorted(set(out.get("required", [])) | set(value))
        else:
            out[key] = value
    return out


def from_schema(schema: dict[str, Any], depth: int = 0) -> st.SearchStrategy[Any]:
    """Instances of a JSON Schema of the subset io/schemas.py uses: const, enum, anyOf/oneOf,
    allOf of if/then branches (one branch is chosen and its if and then merged in), type (or a
    list of types), properties/required, items/minItems/maxItems, minimum/exclusiveMinimum.
    Numbers span the whole float range (no NaN: JSON has none); optional keys come and go."""
    if "const" in schema:
        return st.just(schema["const"])
    if "enum" in schema:
        return st.sampled_from(schema["enum"])
    for key in ("anyOf", "oneOf"):
        if key in schema:
            return st.one_of([from_schema(s, depth) for s in schema[key]])
    if "allOf" in schema:
        rest = {k: v for k, v in schema.items() if k != "allOf"}
        return st.sampled_from(schema["allOf"]).flatmap(lambda b: from_schema(
            _merge(_merge(rest, b.get("if", {})), b.get("then", {})), depth))
    kind = schema.get("type", "object" if "properties" in schema else None)
    if isinstance(kind, list):
        return st.one_of([from_schema({**schema, "type": k}, depth) for k in kind])
    if kind == "object":
        props = schema.get("properties", {})
        required = [k for k in schema.get("required", []) if k in props]
        optional = [k for k in props if k not in required]
        return st.fixed_dictionaries(
            {k: from_schema(props[k], depth + 1) for k in required},
            optional={k: from_schema(props[k], depth + 1) for k in optional} if depth < 4 else {})
    if kind == "array":
        lo = schema.get("minItems", 0)
        hi = schema.get("maxItems", max(lo, 6))
        return st.lists(from_schema(schema.get("items", {}), depth + 1), min_size=lo, max_size=hi)
    if kind == "number":
        lo = schema.get("minimum", schema.get("exclusiveMinimum"))
        return st.floats(min_value=lo, exclude_min="exclusiveMinimum" in schema,
                         allow_nan=False, allow_infinity=False)
    if kind == "integer":
        return st.integers(min_value=schema.get("minimum"), max_value=10**6)
    if kind == "string":
        return st.text(max_size=8)
    if kind == "boolean":
        return st.booleans()
    if kind == "null":
        return st.none()
    return st.one_of(st.none(), st.floats(allow_nan=False), st.text(max_size=4))
