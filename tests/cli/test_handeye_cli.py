"""`calbench calibrate hand-eye` on the ETH and CamOdoCal sets, against their references."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calbench.cli import main
from calbench.geometry.se3 import rotation_angle
from shared_data import SHARED_DATA

ETH = SHARED_DATA / "ethz-robot-arm-sr300-eye-in-hand"
HAND = ETH / "robot_arm_complete_bag_color_and_ir_base_link_sr300_hinge.csv"
EYE = ETH / "robot_arm_complete_bag_color_and_ir_target_ir.csv"
CAMODOCAL = SHARED_DATA / "camodocal-artag-eye-to-hand"


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


@pytest.mark.usefixtures("shared_data")
def test_eth_eye_in_hand_streams_match_the_readme(tmp_path: Path, capsys) -> None:
    out = tmp_path / "he.json"
    assert _run(["calibrate", "hand-eye", "--robot", str(HAND), "--camera", str(EYE),
                 "--camera-poses", "camera-in-target", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "calbench/hand-eye@1" and doc["setup"] == "eye_in_hand"
    # the README's suggested tolerances
    assert doc["time_offset_s"] == pytest.approx(-0.018, abs=0.01)
    X = np.array(doc["T_hand_cam"])
    R_ref = Rotation.from_quat([0.607, -0.372, 0.367, -0.599]).as_matrix()
    assert np.degrees(rotation_angle(X[:3, :3] @ R_ref.T)) < 1.0
    assert np.linalg.norm(X[:3, 3] - [0.0005, -0.0176, 0.0049]) < 0.005
    assert len(doc["outlier_reasons"]) == len(doc["outliers"])
    assert doc["floor_ratio"]["rotation"] == pytest.approx(1.0, abs=0.05)
    text = capsys.readouterr().out
    assert "time offset -17.9 ms (estimated)" in text and "x the floor" in text


@pytest.mark.usefixtures("shared_data")
def test_camodocal_eye_to_hand_pairs_flag_pair_36_with_the_reason(tmp_path: Path,
                                                                  capsys) -> None:
    out = tmp_path / "he.json"
    assert _run(["calibrate", "hand-eye", "--pairs", str(CAMODOCAL / "TransformPairsInput.yml"),
                 "--setup", "eye-to-hand", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["outliers"] == [36] and doc["method"] == "SHAH"
    assert doc["outlier_reasons"][0].startswith("pair 36: whitened residual")
    T_ee_tag = np.array(doc["T_hand_target"])
    published_t = [0.007846, 0.083532, -0.008718]
    published_q = [0.08691, 0.67313, 0.73297, -0.04576]
    R = Rotation.from_quat(published_q).as_matrix()
    assert np.degrees(rotation_angle(T_ee_tag[:3, :3] @ R.T)) < 10.0  # the README's tolerance
    assert np.linalg.norm(T_ee_tag[:3, 3] - published_t) < 0.030
    assert "pair 36" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "match"), [
    (["--setup", "eye-on-hand"], "--setup must be one of"),
    ([], "give either --robot and --camera"),
    (["--camera-poses", "inverse"], "--camera-poses must be one of"),
])
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys, args, match: str) -> None:
    out = tmp_path / "he.json"
    assert _run(["calibrate", "hand-eye", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not out.exists()


def test_a_missing_stream_file_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "robot.csv"
    (tmp_path / "camera.csv").write_text("0 0 0 0 0 0 0 1\n")
    assert _run(["calibrate", "hand-eye", "--robot", str(missing), "--camera",
                 str(tmp_path / "camera.csv"), "--out", str(tmp_path / "o.json")]) == 2
    assert "robot.csv" in capsys.readouterr().err
