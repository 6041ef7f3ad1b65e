"""`calbench calibrate intrinsics` and `calibrate stereo` refuse an oversized image (a
decompression bomb) with exit 2 and one line naming the file, its size and the limit; an
existing result is not touched (issue 15)."""

from __future__ import annotations

from pathlib import Path

import pytest

from bad_input import png_bomb
from calbench.cli import main


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    return int(exc.value.code or 0), err


@pytest.mark.parametrize("command", ["intrinsics", "stereo"])
def test_a_png_bomb_exits_2_naming_it_and_leaves_the_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    bomb = tmp_path / "left01.png"
    bomb.write_bytes(png_bomb())
    out = tmp_path / "result.json"
    out.write_text('{"kept": true}\n')
    if command == "intrinsics":
        argv = ["calibrate", "intrinsics", "--out", str(out), str(bomb), str(bomb), str(bomb)]
    else:
        right = tmp_path / "right01.png"
        right.write_bytes(png_bomb())
        argv = ["calibrate", "stereo", "--out", str(out), "--left", str(bomb), "--right",
                str(right)]
    code, err = _run(argv, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "left01.png is 60000x60000" in lines[0] and "limit of 50 megapixels" in lines[0]
    assert "Traceback" not in err
    assert out.read_text() == '{"kept": true}\n'
