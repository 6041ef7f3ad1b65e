"""`calbench calibrate stereo`: a stereo rig from target images seen by both cameras.

    calbench calibrate stereo --board chessboard --cols 9 --rows 6 --square 0.08 \\
        --left L... --right R... --out STEREO.json [--export opencv-yaml]

`--left` and `--right` each take every file that follows them (shell-expanded globs), up to the
next option. The two sets must pair up: the same number of files, and names that match once
"left"/"right" (or a leading "l"/"r" token) are removed, e.g. left01.jpg <-> right01.jpg or
left/img_07.png <-> right/img_07.png (`io.images.pair_files`). The calibration is
`vision.stereo.calibrate_rig`: each camera's intrinsics from all of its images in which the
target was found, the rig from the pairs found in both. The board options are every command's
(`cli/_board.py`): `--board dotgrid` takes the seed's dot grid (`--cols 17 --rows 13 --square
0.05`, square = dot pitch, and `--dot-radius 0.008`), whose centroids are corrected for
perspective and distortion (0 turns the correction off), as are a circle grid's (`circles`,
`acircles`); `--board charuco` (`--marker`, `--dictionary`) matches a pair by corner id, so the
two cameras may each see a different part of the board.
By default both cameras' intrinsics are refined with the rig (the embedded cameras and their std
are then the stereo bundle's), so the rig's std account for the intrinsics' uncertainty;
`--fix-intrinsics` holds each camera's own calibration fixed, as cv2.stereoCalibrate does by
default, and its std then leave that uncertainty out (with few views, several times the std
given).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from calbench.cli import calibrate_app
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
from calbench.errors import InvalidInputError

if TYPE_CHECKING:
    from calbench.vision.stereo import StereoResult

EXPORTS = ("opencv-yaml",)


def split_sides(args: list[str]) -> tuple[list[Path], list[Path]]:
    """Files after `--left` and after `--right` in the extra arguments; InvalidInputError for
    anything else (an unknown option, a file before either flag)."""
    sides: dict[str, list[Path]] = {"left": [], "right": []}
    current: str | None = None
    for arg in args:
        flag, _, value = arg.partition("=")
        if flag in ("--left", "--right"):
            current = flag[2:]
            if value:
                sides[current].append(Path(value))
        elif arg.startswith("--"):
            raise InvalidInputError(f"unknown option {arg!r}")
        elif current is None:
            raise InvalidInputError(
                f"unexpected argument {arg!r}: image files follow --left or --right"
            )
        else:
            sides[current].append(Path(arg))
    return sides["left"], sides["right"]


def summary(res: StereoResult, n_pairs: int, rejected: list[tuple[str, str]]) -> str:
    """The short human summary printed on stdout; rejected: (pair name, reason)."""
    import numpy as np

    t = res.T_r_l[:3, 3]
    return "\n".join(
        [
            f"baseline {1000 * res.baseline:.2f} ± {1000 * res.std['baseline']:.2f} mm  "
            f"(t_r_l = {1000 * t[0]:+.2f}, {1000 * t[1]:+.2f}, {1000 * t[2]:+.2f} mm)",
            f"rotation {np.degrees(res.rotation):.3f} ± {np.degrees(res.std['rotation']):.3f} deg",
            f"RMS {res.rms_px:.3f} px, epipolar RMS {res.epipolar_rms_px:.3f} px, "
            f"triangulation RMS {1000 * res.triangulation_rms_m:.2f} mm",
            f"pairs used {len(res.used)} of {n_pairs} (start: {res.init})",
        ]
        + [f"  rejected {name}: {why}" for name, why in rejected]
    )



@calibrate_app.command(
    "stereo",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
)
def calibrate_stereo_command(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option("--out", help="Output calbench/stereo@1 JSON file.")],
    board: BoardOpt = "chessboard",
    cols: ColsOpt = 9,
    rows: RowsOpt = 6,
    square: SquareOpt = 0.08,
    marker: MarkerOpt = None,
    dictionary: DictionaryOpt = DEFAULT_DICTIONARY,
    dot_radius: DotRadiusOpt = None,
    export: Annotated[str | None, typer.Option("--export", help="Also write opencv-yaml.")] = None,
    fix_intrinsics: Annotated[
        bool,
        typer.Option(
            "--fix-intrinsics", help="Hold each camera's own intrinsics fixed (std leave them out)."
        ),
    ] = False,
) -> None:
    """Calibrate a stereo rig: --left L... --right R... (the files following each flag)."""
    # here, not at the top: `calbench --help` must not load the numerical libraries
    from calbench.io._document import check_output_path
    from calbench.io.images import pair_files, read_images
    from calbench.io.stereo_format import export_stereo_opencv_yaml, rig_to_dict, write_stereo
    from calbench.vision.stereo import calibrate_rig

    if export is not None and export not in EXPORTS:
        raise InvalidInputError(f"unknown export format {export!r}; use {', '.join(EXPORTS)}")
    check_output_path(out, out.with_suffix(".yaml") if export else None)
    target = board_from_options(board, cols, rows, square, marker=marker,
                                dictionary=dictionary, dot_radius=dot_radius)  # fmt: skip
    pairs = pair_files(*split_sides(list(ctx.args)))
    names_l, names_r = [p.name for p, _ in pairs], [q.name for _, q in pairs]
    cal = calibrate_rig(
        read_images([p for p, _ in pairs], desc="left"),
        read_images([q for _, q in pairs], desc="right"),
        target,
        names_l=names_l,
        names_r=names_r,
        refine_intrinsics=not fix_intrinsics,
    )
    write_stereo(out, rig_to_dict(cal, names_l, names_r, target))
    written = [str(out)]
    if export == "opencv-yaml":
        export_stereo_opencv_yaml(out.with_suffix(".yaml"), cal.stereo)
        written.append(str(out.with_suffix(".yaml")))
    pair_names = [f"{names_l[i]} / {names_r[i]}" for i in cal.pairs]
    rejected = [(pair_names[i], why) for i, why in cal.stereo.rejected]
    typer.echo(summary(cal.stereo, len(pairs), rejected))
    typer.echo(f"wrote {', '.join(written)}")
