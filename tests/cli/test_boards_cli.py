"""Every board through the command line: `calibrate intrinsics` and `calibrate stereo` with
ChArUco and circle grids (the same --board options), `target print` rasterised and detected at
its stated scale, and bad input (exit 2, one clear line)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pymupdf
import pytest

from calbench.cli import main
from calbench.geometry.se3 import from_rotvec_t
from calbench.hardware.sim.render_boards import partial_view, render_board
from calbench.hardware.sim.views import board_views
from calbench.vision.camera import CameraModel
from calbench.vision.detect import detect_board
from calbench.vision.targets import CharucoTarget, Checkerboard, CircleGrid
from shared_data import SHARED_DATA

CHARUCO = sorted(str(p) for p in (SHARED_DATA / "opencv-charuco-5x7").glob("img_0*.jpg"))
ROSI = [str(SHARED_DATA / "rosi-circlegrid-10x10-eye-in-hand" / "images" / f"{k}.png")
        for k in range(15)]  # fmt: skip
CHARUCO_ARGS = ["--board", "charuco", "--cols", "5", "--rows", "7", "--square", "0.04",
                "--marker", "0.02", "--dictionary", "DICT_6X6_250"]  # fmt: skip
ROSI_ARGS = ["--board", "circles", "--cols", "10", "--rows", "10", "--square", "0.025"]
CAMERA = CameraModel(
    np.array([[520.0, 0, 322.0], [0, 518.0, 236.0], [0, 0, 1]]),
    np.array([-0.2, 0.05, 0.0, 0.0, 0.0]),
    (640, 480),
)


def run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.mark.usefixtures("shared_data")
def test_intrinsics_from_the_rosi_circle_grid(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cam.json"
    assert run(["calibrate", "intrinsics", *ROSI_ARGS, "--out", str(out), *ROSI]) == 0
    doc = json.loads(out.read_text())
    assert doc["views_used"] == 15
    fx, fy = doc["K"][0][0], doc["K"][1][1]
    assert abs(fx / 543 - 1) < 0.015 and abs(fy / 543 - 1) < 0.015
    assert "views used 15 of 15" in capsys.readouterr().out


@pytest.mark.usefixtures("shared_data")
def test_intrinsics_from_the_four_charuco_photos(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cam.json"
    assert run(["calibrate", "intrinsics", *CHARUCO_ARGS, "--out", str(out), *CHARUCO]) == 0
    doc = json.loads(out.read_text())
    assert doc["views_used"] == 4 and doc["rms_px"] < 0.25
    # the authors' published calibration, loosely (README: f is poorly determined by 4 views)
    assert abs(doc["K"][0][0] / 452.511 - 1) < 0.025 and abs(doc["K"][1][1] / 456.767 - 1) < 0.025


def _write_views(tmp_path: Path, board, poses, camera=CAMERA, prefix="v") -> list[str]:
    rng = np.random.default_rng(3)
    paths = []
    for k, T in enumerate(poses):
        p = tmp_path / f"{prefix}{k:02d}.png"
        img = render_board(camera, board, T, supersample=2, noise_std=1.0, rng=rng)
        cv2.imwrite(str(p), img)
        paths.append(str(p))
    return paths


def test_intrinsics_from_rendered_charuco_views_with_partial_ones(tmp_path: Path) -> None:
    board = CharucoTarget(5, 7, 0.04, 0.02)
    poses = board_views(CAMERA, board, 8, np.random.default_rng(4), distance=(0.35, 0.6),
                        margin_px=40)  # fmt: skip
    poses += [partial_view(poses[k], board, 0.6, np.pi / 2 * k) for k in range(1, 4)]
    out = tmp_path / "cam.json"
    assert run(["calibrate", "intrinsics", *CHARUCO_ARGS, "--out", str(out),
                *_write_views(tmp_path, board, poses)]) == 0  # fmt: skip
    doc = json.loads(out.read_text())
    assert doc["views_used"] >= 10
    assert abs(doc["K"][0][0] - 520) < 4 * doc["std"]["fx"] + 0.5


def test_stereo_from_charuco_pairs_matched_by_corner_id(tmp_path: Path, capsys) -> None:
    board = CharucoTarget(5, 7, 0.04, 0.02)
    T_r_l = from_rotvec_t(np.array([0.0, -0.05, 0.0]), np.array([-0.12, 0.0, 0.0]))
    poses = board_views(CAMERA, board, 8, np.random.default_rng(5), distance=(0.45, 0.6),
                        also_seen_by=[(CAMERA, T_r_l)], margin_px=30)  # fmt: skip
    # two pairs in which the cameras see different parts of the board
    poses += [partial_view(poses[k], board, 0.45, np.pi * k) for k in (1, 2)]
    left = _write_views(tmp_path, board, poses, prefix="left")
    right = _write_views(tmp_path, board, [T_r_l @ T for T in poses], prefix="right")
    ids = [set(detect_board(cv2.imread(p), board).ids) for p in (left[-1], right[-1])]
    assert ids[0] != ids[1]  # a pair whose views differ, matched by corner id
    out = tmp_path / "rig.json"
    argv = ["calibrate", "stereo", *CHARUCO_ARGS, "--out", str(out), "--left", *left,
            "--right", *right]  # fmt: skip
    assert run(argv) == 0
    doc = json.loads(out.read_text())
    baseline = np.linalg.norm(np.array(doc["T_r_l"])[:3, 3])
    assert abs(baseline - 0.12) < 0.002


def _longest_run(row: np.ndarray) -> int:
    """Length of the longest run of True in a 1-D boolean array."""
    edges = np.flatnonzero(np.diff(np.r_[0, row.astype(int), 0]))
    return int((edges[1::2] - edges[::2]).max()) if len(edges) else 0


def test_target_print_is_detected_at_its_stated_scale(tmp_path: Path, capsys) -> None:
    boards = [
        (CHARUCO_ARGS, CharucoTarget(5, 7, 0.04, 0.02), ".pdf"),
        (["--board", "acircles", "--cols", "4", "--rows", "11", "--square", "0.02"],
         CircleGrid(4, 11, 0.02, True), ".svg"),
        (["--board", "circles", "--cols", "7", "--rows", "6", "--square", "0.03"],
         CircleGrid(7, 6, 0.03, False), ".pdf"),
        (["--board", "chessboard", "--cols", "7", "--rows", "5", "--square", "0.03"],
         Checkerboard(7, 5, 0.03), ".svg"),
    ]  # fmt: skip
    px_per_mm = 5.0
    for args, board, suffix in boards:
        out = tmp_path / f"target{suffix}"
        assert run(["target", "print", *args, "--out", str(out)]) == 0
        page = pymupdf.open(out)[0]
        pix = page.get_pixmap(dpi=round(px_per_mm * 25.4), colorspace=pymupdf.csGRAY)
        img = np.frombuffer(pix.samples, np.uint8).reshape(pix.height, pix.width)
        det = detect_board(img, board)
        assert det.found, det.reason
        # the spacing of the features in the raster is the stated one
        o, u = det.object_points, det.image_points
        i, j = np.triu_indices(len(o), 1)
        scale = np.linalg.norm(u[i] - u[j], axis=1) / np.linalg.norm(o[i] - o[j], axis=1)
        assert np.abs(scale / (px_per_mm * 1000) - 1).max() < 0.003
        # the 100 mm scale bar: the longest dark run along a row below the board
        dark = img[int(u[:, 1].max()) :] < 128
        runs = [_longest_run(row) for row in dark]
        assert abs(max(runs) / px_per_mm - 100.0) < 1.0
    text = page.get_text()
    assert "calbench --board chessboard --cols 7 --rows 5 --square 0.03" in text
    assert "100 mm" in text


@pytest.mark.parametrize(
    ("args", "images", "says"),
    [
        (["--board", "charuco", "--cols", "5", "--rows", "7", "--square", "0.04", "--marker",
          "0.02", "--dictionary", "DICT_4X4_50"], CHARUCO, "wrong dictionary"),
        (["--board", "charuco", "--cols", "5", "--rows", "7", "--square", "0.04", "--marker",
          "0.04"], CHARUCO, "must be positive and smaller than the square"),
        (["--board", "charuco", "--cols", "5", "--rows", "7", "--square", "0.04"], CHARUCO,
         "needs --marker"),
        (["--board", "circles", "--cols", "9", "--rows", "10", "--square", "0.025"], ROSI[:3],
         "wrong grid size"),
        (["--board", "acircles", "--cols", "4", "--rows", "11", "--square", "0.02"], CHARUCO,
         "was not found in any of the 4 images"),
        (["--board", "hexagons"], CHARUCO, "unsupported board 'hexagons'"),
    ],
)  # fmt: skip
@pytest.mark.usefixtures("shared_data")
def test_bad_input_exits_2_with_one_clear_line(tmp_path: Path, capsys, args, images, says):
    out = tmp_path / "cam.json"
    assert run(["calibrate", "intrinsics", *args, "--out", str(out), *images]) == 2
    assert says in _one_error_line(capsys)
    assert not out.exists()


def test_no_board_in_any_image_exits_2(tmp_path: Path, capsys) -> None:
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640, 3), 128, np.uint8))
    argv = ["calibrate", "intrinsics", *CHARUCO_ARGS, "--out", str(tmp_path / "c.json"),
            str(blank), str(blank)]  # fmt: skip
    assert run(argv) == 2
    line = _one_error_line(capsys)
    assert "charuco 5x7 board was not found in any of the 2 images" in line
    assert "no DICT_6X6_250 markers" in line
