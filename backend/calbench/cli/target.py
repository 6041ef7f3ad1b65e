"""`calbench target print`: a board to print, as vector PDF or SVG at true scale.

    calbench target print --board charuco --cols 5 --rows 7 --square 0.04 --marker 0.02 \\
        --dictionary DICT_6X6_250 --out TARGET.pdf

The board options are every command's (`cli/_board.py`); the page carries the board, a 100 mm
scale bar to check the print with a ruler, and the options that read it (`io.target_print`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from calbench.cli import app
from calbench.cli._board import (
    DEFAULT_DICTIONARY,
    BoardOpt,
    ColsOpt,
    DictionaryOpt,
    DotRadiusOpt,
    MarkerOpt,
    RowsOpt,
    SquareOpt,
    board_from_options,
)

target_app = typer.Typer(no_args_is_help=True, help="Calibration targets (boards).")
app.add_typer(target_app, name="target")


@target_app.command("print")
def print_target_command(
    out: Annotated[Path, typer.Option("--out", help="TARGET.pdf or TARGET.svg to write.")],
    board: BoardOpt = "chessboard",
    cols: ColsOpt = 9,
    rows: RowsOpt = 6,
    square: SquareOpt = 0.08,
    marker: MarkerOpt = None,
    dictionary: DictionaryOpt = DEFAULT_DICTIONARY,
    dot_radius: DotRadiusOpt = None,
) -> None:
    """Write a board as a vector PDF or SVG at true scale, with a 100 mm scale bar."""
    # here, not at the top: `calbench --help` must not load the numerical libraries
    from calbench.io._document import check_output_path
    from calbench.io.target_print import board_options, page_size_mm, write_target

    check_output_path(out)
    target = board_from_options(
        board, cols, rows, square, marker=marker, dictionary=dictionary, dot_radius=dot_radius
    )
    write_target(out, target)
    w, h = page_size_mm(target)
    typer.echo(
        f"{board_options(target)}: page {w:.1f} x {h:.1f} mm; print at 100 % and check "
        "the 100 mm scale bar with a ruler"
    )
    typer.echo(f"wrote {out}")
