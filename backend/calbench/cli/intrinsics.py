"""`calbench calibrate intrinsics`: one camera's intrinsics from images of any board."""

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
    from calbench.vision.intrinsics import IntrinsicsResult


def summary(result: IntrinsicsResult, n_images: int, rejected: list[tuple[str, str]]) -> str:
    """The short human summary printed on stdout."""
    from calbench.vision.intrinsics import DIST_NAMES

    cam, std = result.camera, result.std
    pix = "  ".join(
        f"{k} {getattr(cam, k):.2f} ± {std[k]:.2f}" for k in ("fx", "fy", "cx", "cy")
    )
    dist = " ".join(
        f"{DIST_NAMES[i]} {d:+.5f}" for i, d in enumerate(cam.dist) if d != 0.0
    )
    lines = [
        f"camera {cam.image_size[0]}x{cam.image_size[1]}:  {pix}  px",
        f"distortion ({result.distortion_model}): {dist or 'none'}",
        f"RMS {result.rms_px:.3f} px over {len(result.used)} views; "
        f"views used {len(result.used)} of {n_images}, rejected {len(rejected)}",
    ]
    lines += [f"  rejected {name}: {reason}" for name, reason in rejected]
    return "\n".join(lines)


@calibrate_app.command("intrinsics")
def calibrate_intrinsics_command(
    images: Annotated[list[Path], typer.Argument(help="Images of the board, one camera.")],
    out: Annotated[Path, typer.Option("--out", help="Output calbench/camera@1 JSON file.")],
    board: BoardOpt = "chessboard",
    cols: ColsOpt = 9,
    rows: RowsOpt = 6,
    square: SquareOpt = 0.08,
    marker: MarkerOpt = None,
    dictionary: DictionaryOpt = DEFAULT_DICTIONARY,
    dot_radius: DotRadiusOpt = None,
    export: Annotated[
        str | None, typer.Option("--export", help="Also write opencv-yaml or ros-camera-info.")
    ] = None,
    distortion: Annotated[
        str, typer.Option("--distortion", help="auto, k1k2, k1k2p1p2, k1k2p1p2k3 or rational.")
    ] = "auto",
) -> None:
    """Calibrate one camera's intrinsics (Zhang + Levenberg-Marquardt) from images of a board."""
    # here, not at the top: `calbench --help` must not load the numerical libraries
    from calbench.io._document import check_output_path
    from calbench.io.camera_format import EXPORTS, camera_to_dict, export_camera, write_camera
    from calbench.io.images import read_images
    from calbench.vision.detect import detect_board_images, require_board_found
    from calbench.vision.stereo import calibrate_camera_views
    from calbench.vision.targets import dot_radius as board_dot_radius

    if export is not None and export not in EXPORTS:
        raise InvalidInputError(
            f"unknown export format {export!r}; use one of {', '.join(EXPORTS)}"
        )
    check_output_path(out, out.with_suffix(".yaml") if export else None)
    target = board_from_options(board, cols, rows, square, marker=marker,
                                dictionary=dictionary, dot_radius=dot_radius)  # fmt: skip
    detected = detect_board_images(
        read_images(images, desc="detecting"), target, names=[p.name for p in images]
    )
    require_board_found(detected, target)
    calibrated = calibrate_camera_views(
        [d.points() for d in detected.detections], detected.image_size,
        dot_radius=board_dot_radius(target), distortion=distortion,
    )  # fmt: skip
    result = calibrated.result
    names = [detected.names[i] for i in calibrated.found]
    not_found = detected.not_found()
    doc = camera_to_dict(
        result.camera, result=result, view_names=names, rejected_before=not_found
    )
    write_camera(out, doc)
    written = [str(out)]
    if export is not None:
        export_path = out.with_suffix(".yaml")
        export_camera(export_path, result.camera, export, rms_px=result.rms_px,
                      camera_name=out.stem)
        written.append(str(export_path))
    rejected = not_found + [(names[i], reason) for i, reason in result.rejected]
    typer.echo(summary(result, len(images), rejected))
    typer.echo(f"wrote {', '.join(written)}")
