"""Every command with --out checks the path before any work starts (issue 15): an existing
directory where a file is wanted, an existing file where a directory is wanted, a missing parent
directory or a directory we may not write in exits 2 with one line naming --out and the path,
before anything is read or computed; nothing is written and an existing file is untouched."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from bad_input import example
from calbench.cli import main
from calbench.errors import InvalidInputError
from calbench.io import _document
from calbench.io._document import check_output_path


def _argv(tmp_path: Path) -> dict[str, Callable[[Path], list[str]]]:
    """Each command with --out, its other inputs valid files (never reached)."""
    dataset = tmp_path / "dataset.json"
    dataset.write_text(json.dumps(example("kinematic-dataset")))
    robot = tmp_path / "robot.json"
    robot.write_text(json.dumps(example("robot")))
    poses = tmp_path / "poses.csv"
    poses.write_text("0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n")
    image = tmp_path / "left01.png"
    image.write_bytes(b"never read")
    return {
        "calibrate intrinsics": lambda out: ["calibrate", "intrinsics", "--out", str(out),
                                             str(image)],
        "calibrate stereo": lambda out: ["calibrate", "stereo", "--out", str(out), "--left",
                                         str(image), "--right", str(image)],
        "calibrate kinematic": lambda out: ["calibrate", "kinematic", str(dataset), "--out",
                                            str(out)],
        "calibrate hand-eye": lambda out: ["calibrate", "hand-eye", "--out", str(out), "--robot",
                                           str(poses), "--camera", str(poses)],
        "plan kinematic": lambda out: ["plan", "kinematic", str(robot), "--n", "5", "--out",
                                       str(out)],
        "target print": lambda out: ["target", "print", "--out", str(out)],
    }


COMMANDS = ["calibrate intrinsics", "calibrate stereo", "calibrate kinematic",
            "calibrate hand-eye", "plan kinematic", "target print"]


@pytest.fixture
def nothing_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Reading an input or solving anything fails the test: the path is refused first."""
    import calbench.io.images as images
    import calbench.io.kinematic_format as kinematic_format
    import calbench.io.pose_streams_format as pose_streams_format
    import calbench.io.robot_format as robot_format

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before --out was checked")

    for module, name in [(images, "read_images"), (images, "pair_files"),
                         (kinematic_format, "read_kinematic_dataset"),
                         (pose_streams_format, "read_pose_csv"), (robot_format, "read_robot")]:
        monkeypatch.setattr(module, name, forbidden)


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.mark.usefixtures("nothing_runs")
@pytest.mark.parametrize("command", COMMANDS)
def test_an_existing_directory_as_out_exits_2_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    out = tmp_path / "results"
    out.mkdir()
    line = _fails(_argv(tmp_path)[command](out), capsys)
    assert f"cannot write {out} (--out): it is a directory" in line


@pytest.mark.usefixtures("nothing_runs")
@pytest.mark.parametrize("command", COMMANDS)
def test_a_missing_parent_directory_exits_2_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    out = tmp_path / "no" / "such" / "result.json"
    line = _fails(_argv(tmp_path)[command](out), capsys)
    assert f"cannot write {out} (--out): the directory {out.parent} does not exist" in line
    assert not (tmp_path / "no").exists()


@pytest.mark.usefixtures("nothing_runs")
@pytest.mark.parametrize("command", COMMANDS)
def test_a_directory_we_may_not_write_in_exits_2_and_leaves_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    out = tmp_path / "result.json"
    out.write_text("kept\n")
    # the tests may run as root, whom no permission bit stops: the access check is what fails
    real_access = _document.os.access
    monkeypatch.setattr(_document.os, "access", lambda path, mode: False if (
        mode & _document.os.W_OK) else real_access(path, mode))
    line = _fails(_argv(tmp_path)[command](out), capsys)
    assert f"cannot write {out} (--out): no permission to write in {tmp_path}" in line
    assert out.read_text() == "kept\n"


def test_a_parent_that_is_a_file_is_named(tmp_path: Path) -> None:
    (tmp_path / "a.json").write_text("{}")
    with pytest.raises(InvalidInputError, match=r"a.json is not a directory"):
        check_output_path(tmp_path / "a.json" / "b.json")


@pytest.mark.usefixtures("nothing_runs")
def test_an_export_beside_out_is_checked_too(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--export urdf writes OUT.urdf: a directory of that name is refused before solving."""
    (tmp_path / "result.urdf").mkdir()
    argv = _argv(tmp_path)["calibrate kinematic"](tmp_path / "result.json")
    line = _fails([*argv, "--export", "urdf"], capsys)
    assert "result.urdf (--out): it is a directory" in line


def test_sim_dataset_into_an_existing_file_exits_2_and_leaves_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import calbench.hardware.sim as sim

    monkeypatch.setattr(sim, "build_modules", lambda *a, **k: pytest.fail("simulated first"))
    out = tmp_path / "dataset"
    out.write_text("a file\n")
    line = _fails(["sim", "dataset", "--out", str(out)], capsys)
    assert f"cannot write {out} (--out): it is an existing file, not a directory" in line
    assert out.read_text() == "a file\n"
    line = _fails(["sim", "dataset", "--out", str(out / "sub")], capsys)
    assert f"{out} is not a directory" in line


def test_a_new_directory_for_a_data_set_may_be_nested(tmp_path: Path) -> None:
    """Valid input keeps its behaviour: missing levels of an output directory are made."""
    check_output_path(tmp_path / "new" / "deeper", directory=True)
    check_output_path(tmp_path / "existing.json", tmp_path / "existing.yaml", None)


@pytest.mark.parametrize(("square", "message"), [
    ("1e9", "--square: 1e+09 m is beyond the 100 m any bench spans"),
    ("-0.02", "--square: -0.02 m must be positive"),
])
def test_a_board_square_must_be_a_plausible_length(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], square: str, message: str
) -> None:
    """Not an output path, but the same rule at the same door: refused before any work."""
    line = _fails(["target", "print", "--square", square, "--out", str(tmp_path / "t.svg")],
                  capsys)
    assert message in line
