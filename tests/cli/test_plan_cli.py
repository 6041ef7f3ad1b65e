"""`calbench plan kinematic` (FORMATS.md): a designed set within the limits, with prediction."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from calbench.cli import main
from calbench.io.robot_format import write_robot
from calbench.robot.presets import kiwifruit_arm_nominal


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


def test_plan_writes_a_configuration_set_within_the_limits(tmp_path: Path, capsys) -> None:
    robot = tmp_path / "robot.json"
    write_robot(robot, kiwifruit_arm_nominal())
    out = tmp_path / "configs.json"
    assert _run(["plan", "kinematic", str(robot), "--n", "12", "--sigma", "0.001",
                 "--seed", "4", "--candidates", "600", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == {"format", "robot", "joint_names", "configurations", "predicted"}
    assert doc["format"] == "calbench/configurations@1" and doc["robot"] == "kiwifruit-arm"
    q = np.array([c["joints"] for c in doc["configurations"]])
    model = kiwifruit_arm_nominal()
    assert q.shape == (12, 3) and np.all(q >= model.lower) and np.all(q <= model.upper)
    assert set(doc["predicted"]) == {"heldout_rms", "sigma", "variant"}
    assert doc["predicted"]["sigma"] == 0.001 and doc["predicted"]["variant"] == "full"
    assert 0.0002 < doc["predicted"]["heldout_rms"] < 0.002
    text = capsys.readouterr().out
    assert "14 identifiable parameters" in text and "designed   random    floor" in text
    row = next(line.split() for line in text.splitlines()
               if line.startswith("  12 ") and len(line.split()) == 4)
    designed, random, floor = map(float, row[1:4])
    assert floor <= designed < random
    assert designed == pytest.approx(doc["predicted"]["heldout_rms"] * 1e3, abs=0.006)


@pytest.mark.parametrize(("args", "match"), [
    (["--n", "3"], "ask for at least 5"),
    (["--n", "10", "--variant", "daily"], "--variant"),
    (["--n", "10", "--sigma", "0"], "--sigma"),
    (["--n", "10", "--candidates", "15"], "at least 2 n = 20"),
])
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys, args, match: str) -> None:
    robot = tmp_path / "robot.json"
    write_robot(robot, kiwifruit_arm_nominal())
    out = tmp_path / "c.json"
    assert _run(["plan", "kinematic", str(robot), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not out.exists()
