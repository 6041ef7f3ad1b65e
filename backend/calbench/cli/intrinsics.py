"""`calbench calibrate intrinsics`: one camera's intrinsics from checkerboard images."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from calbench.cli import calibrate_app
from calbench.errors import InvalidInputError
from calbench.io.camera_format import EXPORTS, camera_to_dict, export_camera, write_camera
from calbench.io.images import read_images
from calbench.vision.detect import detect_chessboard_images, require_found
from calbench.vision.intrinsics import DIST_NAMES, IntrinsicsResult, calibrate_intrinsics
from calbench.vision.targets import Checkerboard


def summary(result: IntrinsicsResult, n_images: int, rejected: list[tuple[str, str]]) -> str:
    """The short human summary printed on stdout."""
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
    images: Annotated[list[Path], typer.Argument(help="Checkerboard images of one camera.")],
    out: Annotated[Path, typer.Option("--out", help="Output calbench/camera@1 JSON file.")],
    board: Annotated[str, typer.Option("--board", help="Target type: chessboard.")] = (
        "chessboard"
    ),
    cols: Annotated[int, typer.Option("--cols", help="Inner corners along a row.")] = 9,
    rows: Annotated[int, typer.Option("--rows", help="Inner corners along a column.")] = 6,
    square: Annotated[float, typer.Option("--square", help="Square side in metres.")] = 0.08,
    export: Annotated[
        str | None, typer.Option("--export", help="Also write opencv-yaml or ros-camera-info.")
    ] = None,
    distortion: Annotated[
        str, typer.Option("--distortion", help="auto, k1k2, k1k2p1p2, k1k2p1p2k3 or rational.")
    ] = "auto",
) -> None:
    """Calibrate one camera's intrinsics (Zhang + Levenberg-Marquardt) from checkerboard images."""
    if board != "chessboard":
        raise InvalidInputError(f"unsupported board {board!r} for intrinsics; use chessboard")
    if export is not None and export not in EXPORTS:
        raise InvalidInputError(
            f"unknown export format {export!r}; use one of {', '.join(EXPORTS)}"
        )
    target = Checkerboard(cols=cols, rows=rows, square=square)
    detected = detect_chessboard_images(
        read_images(images, desc="detecting"), target, names=[p.name for p in images]
    )
    require_found(detected, target)
    found = detected.found
    object_points = [target.object_points()] * len(found)
    result = calibrate_intrinsics(
        object_points, detected.corners(found), detected.image_size, distortion=distortion
    )
    names = [detected.names[i] for i in found]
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
