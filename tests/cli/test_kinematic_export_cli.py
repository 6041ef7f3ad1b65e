"""`calbench calibrate kinematic --export urdf` on the real positioner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calbench.cli import main
from calbench.io.kinematic_format import read_kinematic_dataset, read_kinematic_result
from calbench.solve.kinematic import evaluate
from shared_data import SHARED_DATA

ROSI = SHARED_DATA / "rosi-kinematic-2axis-positioner/calbench_kinematic_dataset.json"
yourdfpy = pytest.importorskip("yourdfpy")


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


@pytest.mark.usefixtures("shared_data")
def test_export_urdf_writes_the_calibrated_arm_in_the_measurement_frame(tmp_path: Path,
                                                                         capsys) -> None:
    out = tmp_path / "result.json"
    assert _run(["calibrate", "kinematic", str(ROSI), "--export", "urdf",
                 "--out", str(out)]) == 0
    assert "URDF written to" in capsys.readouterr().out
    data = read_kinematic_dataset(ROSI)
    result = read_kinematic_result(out)
    urdf = yourdfpy.URDF.load(str(out.with_suffix(".urdf")), build_scene_graph=True,
                              load_meshes=False)
    predicted = data.points + evaluate(result, data).residuals  # the result's predictions
    for q, p in zip(data.joints[::20], predicted[::20], strict=True):
        urdf.update_cfg(q)
        T = urdf.get_transform("tool", data.measurement_frame)
        np.testing.assert_allclose(T[:3, 3], p, atol=1e-9)


def test_an_unknown_export_exits_2_before_writing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "result.json"
    assert _run(["calibrate", "kinematic", str(ROSI), "--export", "sdf",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--export must be 'urdf'" in err[0]
    assert not out.exists()
