"""`calbench sim dataset` writes what FORMATS.md promises, consistent with its truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from calbench.cli import main
from calbench.geometry.se3 import invert, transform_points
from calbench.io.camera_format import camera_from_dict
from calbench.io.images import read_image
from calbench.io.kinematic_format import read_kinematic_dataset
from calbench.io.robot_format import robot_from_dict
from calbench.vision.camera import project_points
from calbench.vision.detect import detect_chessboard
from calbench.vision.targets import Checkerboard


def _run(args: list[str]) -> int:
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    return int(exit_info.value.code or 0)


def test_robonaut_dataset_has_images_truth_and_a_closed_loop_kinematic_set(
    tmp_path: Path, capsys
) -> None:
    out = tmp_path / "ds"
    code = _run(["sim", "dataset", "--preset", "robonaut", "--seed", "1", "--out", str(out),
                 "--views", "3", "--stereo-views", "2", "--samples", "12"])
    assert code == 0
    assert "robonaut" in capsys.readouterr().out
    for side in ("left", "right"):
        assert len(list((out / "intrinsics" / side).glob("*.png"))) == 3
    left = sorted(p.name for p in (out / "stereo" / "left").glob("*.png"))
    right = sorted(p.name for p in (out / "stereo" / "right").glob("*.png"))
    assert left == right and len(left) == 2

    truth = json.loads((out / "truth.json").read_text())
    assert truth["stereo"]["format"] == "calbench/stereo@1"
    assert {"T_w_r", "robot", "T_b_w", "encoder_offsets", "camera_chain"} <= set(truth)
    # An image's board corners are where the true camera puts them.
    name = "stereo/left/" + left[0]
    camera = camera_from_dict(truth["stereo"]["left"])
    det = detect_chessboard(read_image(out / name), Checkerboard())
    expected = project_points(camera, Checkerboard().object_points(), truth["views"][name]["T_c_t"])
    assert det.found and np.abs(det.corners - expected).max() < 0.1

    # The true arm and neck map the data set's readings to the true points (closed loop).
    data = read_kinematic_dataset(out / "kinematic.json")
    assert data.camera_chain is not None and data.camera_joints.shape == (12, 3)
    arm, neck = robot_from_dict(truth["robot"]), robot_from_dict(truth["camera_chain"])
    tips = arm.tool_points(data.joints)
    eyes = neck.link_transforms(data.camera_joints)
    true_e = np.array(
        [transform_points(invert(T), p[None])[0] for T, p in zip(eyes, tips, strict=True)]
    )
    np.testing.assert_allclose(true_e, truth["kinematic_true_points"], atol=1e-9)
    assert np.linalg.norm(data.points - true_e, axis=1).max() < 0.05


def test_kiwifruit_dataset_points_are_marks_in_the_world_frame(tmp_path: Path) -> None:
    out = tmp_path / "kiwi"
    assert _run(["sim", "dataset", "--preset", "kiwifruit", "--out", str(out), "--views", "3",
                 "--stereo-views", "1", "--samples", "9"]) == 0
    truth = json.loads((out / "truth.json").read_text())
    data = read_kinematic_dataset(out / "kinematic.json")
    assert data.measurement_frame == "world" and data.camera_chain is None
    tips_w = transform_points(invert(np.array(truth["T_b_w"])),
                              robot_from_dict(truth["robot"]).tool_points(data.joints))
    assert np.abs(tips_w - data.points).max() < 0.001  # marks measured to ~0.1 mm


def test_unknown_preset_exits_2_with_one_line(tmp_path: Path, capsys) -> None:
    assert _run(["sim", "dataset", "--preset", "apple", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown preset 'apple'" in err[0]
