"""`calbench calibrate kinematic` and `calbench evaluate kinematic` on the real positioner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from calbench.cli import main
from shared_data import SHARED_DATA

ROSI = SHARED_DATA / "rosi-kinematic-2axis-positioner/calbench_kinematic_dataset.json"


pytestmark = pytest.mark.usefixtures("shared_data")  # every test reads the real set


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


def test_calibrate_writes_a_result_and_a_summary(tmp_path: Path, capsys) -> None:
    out = tmp_path / "result.json"
    assert _run(["calibrate", "kinematic", str(ROSI), "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["format"] == "calbench/kinematic-result@1"
    assert result["variant"] == "full"
    assert result["fit"]["rms"] < 0.6e-3  # the data set's README: below 0.6 mm from the prior
    text = capsys.readouterr().out
    assert "before: mean 135.712 mm" in text
    assert "after:  mean 0.374 mm" in text
    assert "joints[1].alpha" in text  # held at nominal, and said so


def test_offsets_variant_and_evaluate_with_verbose(tmp_path: Path, capsys) -> None:
    out = tmp_path / "offsets.json"
    assert _run(["calibrate", "kinematic", str(ROSI), "--variant", "offsets",
                 "--out", str(out)]) == 0
    assert json.loads(out.read_text())["variant"] == "offsets"
    capsys.readouterr()
    full = tmp_path / "full.json"
    assert _run(["calibrate", "kinematic", str(ROSI), "--out", str(full)]) == 0
    capsys.readouterr()
    assert _run(["evaluate", "kinematic", str(full), str(ROSI), "--verbose"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 206
    assert lines[0].startswith("1593701755\t")
    assert lines[-1].startswith("mean 0.374 mm, max 0.843 mm")


def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys) -> None:
    doc = json.loads(ROSI.read_text())
    doc["samples"][7]["joints"] = [0.1]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert _run(["calibrate", "kinematic", str(bad), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "bad.json" in err[0] and "sample '1593702049'" in err[0] and "2 values" in err[0]
    assert not (tmp_path / "r.json").exists()


def test_unknown_variant_exits_2(tmp_path: Path, capsys) -> None:
    code = _run(["calibrate", "kinematic", str(ROSI), "--variant", "daily-ish",
                 "--out", str(tmp_path / "r.json")])
    assert code == 2
    assert "--variant must be 'full' or 'offsets'" in capsys.readouterr().err
