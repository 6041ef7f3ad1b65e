"""The simulator's ground truth as a document, "calbench/sim-truth@1".

The published calibration document's keys (FORMATS.md: module_id, stereo = calbench/stereo@1
with F and E, T_w_r, robot = calbench/robot@1 mapping the current encoder readings to the tool
point, T_b_w) plus "encoder_offsets" (rad, true angle - reading, per joint) and, for a module
with a neck, "camera_chain" (robot@1, readings to the eye frame) and "camera_encoder_offsets".
What the simulator's truth endpoint serves and `sim dataset` writes as truth.json (which adds
the data set's own keys, `hardware.sim.dataset`). It lives here rather than in `io/` because
io sits below hardware and cannot know `SimTruth`; it is built from io's stereo and robot
documents.
"""

from __future__ import annotations

from typing import Any

from calbench.hardware.sim.spec import SimTruth
from calbench.io.robot_format import robot_to_dict
from calbench.io.stereo_format import stereo_to_dict
from calbench.vision.stereo import StereoRig

TRUTH_FORMAT = "calbench/sim-truth@1"


def truth_to_dict(truth: SimTruth) -> dict[str, Any]:
    """The document (module docstring) of the simulator's ground truth, JSON-ready."""
    rig = truth.stereo
    doc: dict[str, Any] = {
        "format": TRUTH_FORMAT,
        "module_id": truth.module_id,
        # every stereo@1 key; rms_px and epipolar_rms_px are null: the truth was not fitted
        "stereo": stereo_to_dict(StereoRig(rig.left, rig.right, rig.T_r_l)),
        "T_w_r": truth.T_w_r.tolist(),
        "robot": robot_to_dict(truth.robot),
        "T_b_w": truth.T_b_w.tolist(),
        "encoder_offsets": truth.encoder_offsets.tolist(),
    }
    if truth.camera_chain is not None and truth.camera_encoder_offsets is not None:
        doc["camera_chain"] = robot_to_dict(truth.camera_chain)
        doc["camera_encoder_offsets"] = truth.camera_encoder_offsets.tolist()
    return doc
