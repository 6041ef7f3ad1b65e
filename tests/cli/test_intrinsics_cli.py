"""`calbench calibrate intrinsics` on real images: the camera@1 file, exports, the summary, and
exit status 2 with one clear line for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from calbench.cli import main
from calbench.io.camera_format import read_camera
from shared_data import SHARED_DATA

DATA = SHARED_DATA / "opencv-stereo-chessboard-9x6"
LEFT = sorted(str(p) for p in DATA.glob("left*.jpg"))
ARGS = ["calibrate", "intrinsics", "--board", "chessboard", "--cols", "9", "--rows", "6",
        "--square", "0.025"]


pytestmark = pytest.mark.usefixtures("shared_data")  # every test reads the real set


def run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


def test_calibrates_real_images_and_writes_camera_and_opencv_yaml(tmp_path: Path, capsys) -> None:
    out = tmp_path / "left.json"
    assert run([*ARGS, "--out", str(out), "--export", "opencv-yaml", *LEFT]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "calbench/camera@1" and doc["views_used"] == 14
    camera = read_camera(out)
    assert abs(camera.fx - 536.32) < 0.01 * 536.32  # the data set's reference, within 1 %
    stdout = capsys.readouterr().out
    assert "fx" in stdout and "RMS" in stdout and "views used 14 of 14" in stdout
    fs = cv2.FileStorage(str(tmp_path / "left.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("camera_matrix").mat()[0, 0] == pytest.approx(camera.fx)


def test_ros_export_and_rejected_images_are_listed(tmp_path: Path, capsys) -> None:
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), cv2.imread(LEFT[0]) * 0 + 128)
    out = tmp_path / "cam.json"
    argv = [*ARGS, "--out", str(out), "--export", "ros-camera-info", *LEFT[:5], str(blank)]
    assert run(argv) == 0
    doc = json.loads(out.read_text())
    assert doc["views_rejected"] == [{"image": "blank.png", "reason": "board not found"}]
    assert "distortion_model: plumb_bob" in (tmp_path / "cam.yaml").read_text()
    assert "rejected blank.png: board not found" in capsys.readouterr().out


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    return err[0]


def test_wrong_board_size_exits_2(tmp_path: Path, capsys) -> None:
    argv = ["calibrate", "intrinsics", "--cols", "8", "--rows", "6", "--out",
            str(tmp_path / "c.json"), *LEFT[:3]]
    assert run(argv) == 2
    line = _one_error_line(capsys)
    assert "8x6 board was not found in any of the 3 images" in line and "wrong board size" in line
    assert not (tmp_path / "c.json").exists()


def test_too_few_usable_views_exits_2(tmp_path: Path, capsys) -> None:
    assert run([*ARGS, "--out", str(tmp_path / "c.json"), *LEFT[:2]]) == 2
    assert "at least 3 usable views" in _one_error_line(capsys)


def test_truncated_or_missing_image_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    cut = tmp_path / "left99.jpg"
    data = Path(LEFT[0]).read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert run([*ARGS, "--out", str(tmp_path / "c.json"), *LEFT[:4], str(cut)]) == 2
    assert "left99.jpg is truncated" in _one_error_line(capsys)
    assert run([*ARGS, "--out", str(tmp_path / "c.json"), str(tmp_path / "gone.jpg")]) == 2
    assert "gone.jpg does not exist" in _one_error_line(capsys)


def test_unknown_export_exits_2(tmp_path: Path, capsys) -> None:
    assert run([*ARGS, "--out", str(tmp_path / "c.json"), "--export", "matlab", *LEFT[:3]]) == 2
    assert "unknown export format 'matlab'" in _one_error_line(capsys)
