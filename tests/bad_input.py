"""Hostile inputs shared by the io and command-line tests of issue 15."""

from __future__ import annotations

import copy
import functools
import json
import struct
import zlib
from typing import Any

import numpy as np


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
                             T_measurement_base=T, sigma=0.0005, rng=rng)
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
