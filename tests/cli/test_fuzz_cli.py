"""The commands fed broken input (issue 15): the documents of tests/bad_input.py (broken, from
the schemas, truncated) as the files of `calibrate kinematic`, `evaluate kinematic`, `plan
kinematic` and `calibrate hand-eye`, and corrupted image bytes to `calibrate intrinsics`. Allowed:
exit 0, or exit 2 with one `error:` line; never another exception or a traceback, and an
existing result file is never changed by a failed run. Derandomised, fixed example counts."""

from __future__ import annotations

import json
import tempfile
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bad_input import broken_text, example
from calbench.cli import main

FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=30,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
KEPT = "an earlier result, kept\n"
# runs by command and exit status, printed at the end of the module (pytest -s)
OUTCOMES: Counter[tuple[str, int]] = Counter()


@pytest.fixture(scope="module", autouse=True)
def _tally() -> Iterator[None]:
    yield
    if OUTCOMES:
        print(f"\nfuzzed commands: {sum(OUTCOMES.values())} runs; " + ", ".join(
            f"{cmd} exit {code}: {n}" for (cmd, code), n in sorted(OUTCOMES.items())))


def run_command(
    argv: Callable[[Path], list[str]], capsys: pytest.CaptureFixture[str]
) -> tuple[int, str]:
    """Run calbench in-process on argv(out) with an existing result at out; assert the
    contract and return the exit status and stderr."""
    capsys.readouterr()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        out.write_text(KEPT)
        with pytest.raises(SystemExit) as exc:
            main(argv(out))
        code = exc.value.code or 0
        err = capsys.readouterr().err
        OUTCOMES[(" ".join(argv(out)[:2]), int(code))] += 1
        assert "Traceback" not in err
        assert code in (0, 2), err
        if code == 2:
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("error: ") and len(lines[0]) > 8, err
            assert out.read_text() == KEPT, "a failed run changed the existing result"
    return int(code), err


def _file(tmp: Path, name: str, data: bytes) -> Path:
    path = tmp / name
    path.write_bytes(data)
    return path


@FUZZ
@given(text=broken_text("kinematic-dataset"))
def test_calibrate_kinematic_on_broken_datasets(text: bytes, capsys, tmp_path: Path) -> None:
    dataset = _file(tmp_path, "dataset.json", text)
    run_command(lambda out: ["calibrate", "kinematic", str(dataset), "--out", str(out),
                             "--variant", "offsets"], capsys)


@FUZZ
@given(text=broken_text("kinematic-result"))
def test_evaluate_kinematic_on_broken_results(text: bytes, capsys, tmp_path: Path) -> None:
    result = _file(tmp_path, "result_in.json", text)
    dataset = _file(tmp_path, "dataset.json", json.dumps(example("kinematic-dataset")).encode())
    run_command(lambda out: ["evaluate", "kinematic", str(result), str(dataset)], capsys)


@settings(FUZZ, max_examples=20)
@given(text=broken_text("robot"))
def test_plan_kinematic_on_broken_robots(text: bytes, capsys, tmp_path: Path) -> None:
    robot = _file(tmp_path, "robot.json", text)
    run_command(lambda out: ["plan", "kinematic", str(robot), "--n", "8", "--candidates", "16",
                             "--out", str(out)], capsys)


def _poses(axes: int) -> str:
    """12 timed poses rotating about z only (axes 1: degenerate) or about x and z."""
    from scipy.spatial.transform import Rotation

    rows = []
    for k in range(12):
        rotvec = [0.3 * np.sin(k) if axes > 1 else 0.0, 0.0, 0.25 * k]
        q = Rotation.from_rotvec(rotvec).as_quat()
        rows.append(f"{0.2 * k:.1f} {0.1 * np.sin(k):.4f} {0.05 * k:.3f} 0.3 "
                    + " ".join(f"{v:.8f}" for v in q))
    return "\n".join(rows) + "\n"


POSES = _poses(2)


@settings(FUZZ, max_examples=20)
@given(at=st.integers(0, len(POSES)), junk=st.sampled_from(
    ["", "nan", "-inf", "1e400", "1e300", "x", "\x00", "0 0 0 0 0 0 0 0\n", "9" * 400]))
def test_calibrate_hand_eye_on_broken_pose_streams(at: int, junk: str, capsys,
                                                   tmp_path: Path) -> None:
    robot = _file(tmp_path, "robot.csv", (POSES[:at] + junk + POSES[at:]).encode())
    camera = _file(tmp_path, "camera.csv", POSES.encode())
    run_command(lambda out: ["calibrate", "hand-eye", "--robot", str(robot), "--camera",
                             str(camera), "--out", str(out)], capsys)


def _png() -> bytes:
    image = np.zeros((48, 64, 3), np.uint8)
    image[::8, ::8] = 255
    ok, data = cv2.imencode(".png", image)
    assert ok
    return data.tobytes()


PNG = _png()


@settings(FUZZ, max_examples=30)
@given(at=st.integers(0, len(PNG) - 1), value=st.binary(min_size=1, max_size=8),
       cut=st.integers(1, len(PNG)))
def test_calibrate_intrinsics_on_corrupted_images(at: int, value: bytes, cut: int, capsys,
                                                  tmp_path: Path) -> None:
    data = (PNG[:at] + value + PNG[at + len(value):])[:cut]
    image = _file(tmp_path, "left01.png", data)
    run_command(lambda out: ["calibrate", "intrinsics", "--out", str(out), str(image),
                             str(image), str(image)], capsys)


# --- the issue's cases, each a class now refused at the boundary ------------------------------

@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d["samples"][12]["joints"].__setitem__(0, 1e300),
     "samples[12].joints[0]: 1e+300 rad is outside the joint limits"),
    (lambda d: d.update(T_measurement_base=(np.diag([2.0, 2.0, 2.0, 1.0])).tolist()),
     "T_measurement_base is not a rigid transform"),
])
def test_the_issues_datasets_exit_2_and_leave_the_result(change, message: str, capsys,
                                                        tmp_path: Path) -> None:
    doc = example("kinematic-dataset")
    change(doc)
    dataset = _file(tmp_path, "dataset.json", json.dumps(doc).encode())
    code, err = run_command(
        lambda out: ["calibrate", "kinematic", str(dataset), "--out", str(out)], capsys)
    assert code == 2 and message in err


def test_found_hand_eye_motions_about_one_axis_exit_2_not_a_linalg_error(
    capsys, tmp_path: Path
) -> None:
    """np.linalg.LinAlgError (singular matrix) from park_martin before."""
    robot = _file(tmp_path, "robot.csv", _poses(1).encode())
    camera = _file(tmp_path, "camera.csv", _poses(1).encode())
    code, err = run_command(lambda out: ["calibrate", "hand-eye", "--robot", str(robot),
                                         "--camera", str(camera), "--out", str(out)], capsys)
    assert code == 2 and "rotate about one axis only" in err
