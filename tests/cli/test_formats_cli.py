"""The command line as FORMATS.md states it: its commands and flags, exit 0 / 2 with one line on
stderr, results to --out (never clobbered by a failure), a short summary on stdout."""

from __future__ import annotations

import errno
import json
import os
import re
from pathlib import Path
from typing import Any

import pytest
import typer

import calbench.cli.intrinsics
import calbench.cli.kinematic
import calbench.cli.sim
import calbench.cli.stereo  # noqa: F401  (registers the commands checked below)
from calbench.cli import app, main
from calbench.io import _document
from shared_data import SHARED_DATA

ROSI = SHARED_DATA / "rosi-kinematic-2axis-positioner/calbench_kinematic_dataset.json"
PREVIOUS = b'{"format": "calbench/kinematic-result@1", "note": "the result of last week"}\n'

# FORMATS.md's synopsis: command path -> the flags it names (--left/--right are parsed by the
# stereo command itself from the files following each flag)
SYNOPSIS = {
    ("calibrate", "intrinsics"): {"--board", "--cols", "--rows", "--square", "--out"},
    ("calibrate", "stereo"): {"--board", "--cols", "--rows", "--square", "--out"},
    ("calibrate", "kinematic"): {"--variant", "--out"},
    ("sim", "dataset"): {"--preset", "--seed", "--out"},
}


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    return lines[0]


@pytest.mark.parametrize("path", list(SYNOPSIS))
def test_every_formats_md_command_takes_its_flags(path: tuple[str, str]) -> None:
    group: Any = typer.main.get_command(app)
    command = group.commands[path[0]].commands[path[1]]
    flags = {opt for p in command.params for opt in p.opts}
    assert SYNOPSIS[path] <= flags


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate", "kinematic", str(ROSI)], r"Missing option '--out'"),
        (["calibrate", "kinematic", str(ROSI), "--out"], r"'--out' requires an argument"),
        (["calibrate", "kinematic", "--out", "r.json"], r"Missing argument"),
        (["calibrate", "kinematic", str(ROSI), "--out", "r.json", "--bogus"], r"--bogus"),
        (["calibrate", "intrinsics", "--cols", "nine", "--out", "c.json", "a.png"], r"--cols"),
        (["calibrate", "nonsense"], r"No such command 'nonsense'"),
    ],
)
def test_a_command_line_that_does_not_parse_exits_2_with_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run(argv) == 2
    assert re.search(message, _one_error_line(capsys))


@pytest.mark.usefixtures("shared_data")
def test_a_nan_dataset_exits_2_and_leaves_the_existing_result_byte_identical(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(ROSI.read_text())
    doc["samples"][3]["point"][1] = float("nan")
    bad = tmp_path / "nan.json"
    bad.write_text(json.dumps(doc))  # Python writes the NaN literal other tools write too
    out = tmp_path / "RESULT.json"
    out.write_bytes(PREVIOUS)
    assert _run(["calibrate", "kinematic", str(bad), "--out", str(out)]) == 2
    line = _one_error_line(capsys)
    assert "nan.json" in line and "not a finite number" in line
    assert out.read_bytes() == PREVIOUS and sorted(tmp_path.iterdir()) == [out, bad]


@pytest.mark.usefixtures("shared_data")
def test_a_write_failure_exits_2_and_leaves_the_existing_result_byte_identical(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "RESULT.json"
    out.write_bytes(PREVIOUS)

    def disk_full(fd: int) -> None:  # the result's bytes are already in the temporary file
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(_document.os, "fsync", disk_full)
    assert _run(["calibrate", "kinematic", str(ROSI), "--out", str(out)]) == 2
    assert "No space left on device" in _one_error_line(capsys)
    assert out.read_bytes() == PREVIOUS and sorted(tmp_path.iterdir()) == [out]


@pytest.mark.usefixtures("shared_data")
def test_a_crash_while_serialising_leaves_the_existing_result_byte_identical(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "RESULT.json"
    out.write_bytes(PREVIOUS)

    def broken_dumps(*args: Any, **kwargs: Any) -> str:
        raise MemoryError("simulated")

    monkeypatch.setattr(json, "dumps", broken_dumps)
    with pytest.raises(MemoryError):
        main(["calibrate", "kinematic", str(ROSI), "--out", str(out)])
    assert out.read_bytes() == PREVIOUS and sorted(tmp_path.iterdir()) == [out]


@pytest.mark.usefixtures("shared_data")
def test_a_successful_run_replaces_the_result_and_prints_a_short_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "RESULT.json"
    out.write_bytes(PREVIOUS)
    assert _run(["calibrate", "kinematic", str(ROSI), "--variant", "offsets",
                 "--out", str(out)]) == 0  # fmt: skip
    captured = capsys.readouterr()
    assert captured.err == "" and 1 <= len(captured.out.splitlines()) <= 8
    assert json.loads(out.read_text())["variant"] == "offsets"
    assert sorted(tmp_path.iterdir()) == [out] and os.access(out, os.R_OK)


def test_an_intrinsics_run_on_a_missing_image_leaves_the_existing_camera_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "CAMERA.json"
    out.write_bytes(PREVIOUS)
    argv = ["calibrate", "intrinsics", "--board", "chessboard", "--cols", "9", "--rows", "6",
            "--square", "0.08", "--out", str(out), str(tmp_path / "img_01.png")]  # fmt: skip
    assert _run(argv) == 2
    assert "img_01.png" in _one_error_line(capsys)
    assert out.read_bytes() == PREVIOUS


@pytest.mark.usefixtures("shared_data")
def test_an_output_directory_that_does_not_exist_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "missing" / "RESULT.json"
    assert _run(["calibrate", "kinematic", str(ROSI), "--out", str(out)]) == 2
    assert f"cannot write {out}" in _one_error_line(capsys)
