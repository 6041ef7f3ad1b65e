"""`calbench calibrate stereo`: a stereo rig from target images seen by both cameras.

    calbench calibrate stereo --board chessboard --cols 9 --rows 6 --square 0.08 \\
        --left L... --right R... --out STEREO.json [--export opencv-yaml]

`--left` and `--right` each take every file that follows them (shell-expanded globs), up to the
next option. The two sets must pair up: the same number of files, and names that match once
"left"/"right" (or a leading "l"/"r" token) are removed, e.g. left01.jpg <-> right01.jpg or
left/img_07.png <-> right/img_07.png. Each camera's intrinsics are calibrated from all of its
images in which the target was found; the rig from the pairs found in both. `--board dotgrid`
takes the seed's dot grid (`--cols 17 --rows 13 --square 0.05`, square = dot pitch, and
`--dot-radius 0.008`): a dot's detected centre is the centroid of its image, which perspective
and distortion move off the image of its centre, so each camera's centroids are corrected by
`vision.intrinsics.dot_bias` at the poses of a first calibration, which is then repeated
(DOT_ROUNDS).
By default both cameras' intrinsics are refined with the rig (the embedded cameras and their std
are then the stereo bundle's), so the rig's std account for the intrinsics' uncertainty;
`--fix-intrinsics` holds each camera's own calibration fixed, as cv2.stereoCalibrate does by
default, and its std then leave that uncertainty out (with few views, several times the std
given).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from calbench.cli import calibrate_app
from calbench.cli._detect import detect_files
from calbench.errors import InvalidInputError
from calbench.io.camera_format import camera_to_dict
from calbench.io.stereo_format import export_stereo_opencv_yaml, stereo_to_dict, write_stereo
from calbench.vision.camera import CameraModel
from calbench.vision.intrinsics import IntrinsicsResult, calibrate_intrinsics, corrected_centroids
from calbench.vision.stereo import (
    StereoResult,
    board_pose,
    calibrate_stereo,
    stereo_views,
    target_points,
    target_symmetries,
)
from calbench.vision.targets import Checkerboard, DotGrid

MIN_PAIRS = 3
"""Fewest image pairs, with the target found in both, that the rig is calibrated from."""

DOT_ROUNDS = 2
"""Dot-centroid corrections, each followed by a new intrinsics calibration (the offsets depend
only weakly on the pose, so a second round changes them by far less than the noise)."""

EXPORTS = ("opencv-yaml",)
_SIDE = re.compile(r"left|right|(?:^|(?<=[_\-. ]))[lr](?=[_\-. \d])", re.IGNORECASE)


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


def pair_key(path: Path) -> str:
    """The name a left and a right image share: the file name without its side marker."""
    return _SIDE.sub("", path.name.lower(), count=1)


def pair_files(left: list[Path], right: list[Path]) -> list[tuple[Path, Path]]:
    """Left/right pairs by matching names; InvalidInputError when the sets do not pair up."""
    if not left or not right:
        raise InvalidInputError("give the images of both cameras: --left L... --right R...")
    if len(left) != len(right):
        raise InvalidInputError(
            f"{len(left)} left images but {len(right)} right images: the sets must pair up"
        )
    by_key = {pair_key(p): p for p in right}
    pairs = []
    for p in left:
        q = by_key.get(pair_key(p))
        if q is None:
            raise InvalidInputError(
                f"left image {p.name} has no right partner (expected a name like "
                f"{p.name.replace('left', 'right')} among the right images)"
            )
        pairs.append((p, q))
    if len({q for _, q in pairs}) != len(pairs):
        raise InvalidInputError("several left images match the same right image name")
    return pairs


def _detect(paths: list[Path], target, desc: str):
    """(image_size, per file: (object points, pixels) or None) for one camera."""
    _, size, points = detect_files(paths, lambda image: target_points(image, target), desc=desc)
    return size, list(points)


def _calibrate_camera(
    dets: list, ok: list[int], size: tuple[int, int], dot_radius: float
) -> tuple[IntrinsicsResult, list]:
    """IntrinsicsResult from the detections `ok`, and the detections it was fitted to: for a dot
    grid (dot_radius > 0, metres) the centroids corrected at the previous round's poses."""
    raw = list(dets)
    result = calibrate_intrinsics([dets[i][0] for i in ok], [dets[i][1] for i in ok], size)
    for _ in range(DOT_ROUNDS if dot_radius > 0 else 0):
        dets = list(raw)
        for j, i in enumerate(ok):
            obj, uv = raw[i]
            T = (
                result.T_c_w[result.used.index(j)]
                if j in result.used
                else board_pose(result.camera, obj, uv)
            )
            dets[i] = (obj, corrected_centroids(result.camera, T, obj, uv, dot_radius))
        result = calibrate_intrinsics([dets[i][0] for i in ok], [dets[i][1] for i in ok], size)
    return result, dets


def _refined_doc(doc: dict, camera: CameraModel, std: dict) -> dict:
    """A camera@1 document with the stereo bundle's intrinsics and their std (the views and
    rms_px stay those of the camera's own calibration)."""
    bare = camera_to_dict(camera)
    return {
        **doc,
        "K": bare["K"],
        "dist": bare["dist"],
        "std": {k: [float(x) for x in v] if k == "dist" else float(v) for k, v in std.items()},
    }


def summary(res: StereoResult, n_pairs: int, rejected: list[tuple[str, str]]) -> str:
    """The short human summary printed on stdout; rejected: (pair name, reason)."""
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
    board: Annotated[str, typer.Option("--board", help="chessboard or dotgrid.")] = "chessboard",
    cols: Annotated[int, typer.Option("--cols", help="Inner corners (dots) along a row.")] = 9,
    rows: Annotated[int, typer.Option("--rows", help="Inner corners (dots) along a column.")] = 6,
    square: Annotated[float, typer.Option("--square", help="Square side or pitch, m.")] = 0.08,
    dot_radius: Annotated[
        float, typer.Option("--dot-radius", help="Dot radius, m (dotgrid; 0: no correction).")
    ] = DotGrid().dot_radius,
    export: Annotated[str | None, typer.Option("--export", help="Also write opencv-yaml.")] = None,
    fix_intrinsics: Annotated[
        bool,
        typer.Option(
            "--fix-intrinsics", help="Hold each camera's own intrinsics fixed (std leave them out)."
        ),
    ] = False,
) -> None:
    """Calibrate a stereo rig: --left L... --right R... (the files following each flag)."""
    if board not in ("chessboard", "dotgrid"):
        raise InvalidInputError(f"unsupported board {board!r}; use chessboard or dotgrid")
    if export is not None and export not in EXPORTS:
        raise InvalidInputError(f"unknown export format {export!r}; use {', '.join(EXPORTS)}")
    if board == "dotgrid" and not 0 <= dot_radius < square / 2:
        raise InvalidInputError(
            f"--dot-radius must be >= 0 and below half the pitch ({square / 2} m), "
            f"got {dot_radius} m"
        )
    pairs = pair_files(*split_sides(list(ctx.args)))
    target = (
        Checkerboard(cols, rows, square)
        if board == "chessboard"
        else DotGrid(cols, rows, square, dot_radius)
    )
    size_l, det_l = _detect([p for p, _ in pairs], target, "left")
    size_r, det_r = _detect([q for _, q in pairs], target, "right")
    cameras, docs, found = [], [], []
    for name, size, dets, files in (
        ("left", size_l, det_l, [p for p, _ in pairs]),
        ("right", size_r, det_r, [q for _, q in pairs]),
    ):
        ok = [i for i, d in enumerate(dets) if d is not None]
        if len(ok) < MIN_PAIRS:
            raise InvalidInputError(
                f"the {board} was found in only {len(ok)} of {len(files)} {name} images; "
                f"need at least {MIN_PAIRS}"
            )
        result, dets = _calibrate_camera(dets, ok, size, dot_radius if board == "dotgrid" else 0.0)
        cameras.append(result.camera)
        found.append(dets)
        missed = [
            (files[i].name, f"{board} not found") for i in range(len(files)) if dets[i] is None
        ]
        docs.append(
            camera_to_dict(
                result.camera,
                result=result,
                view_names=[files[i].name for i in ok],
                rejected_before=missed,
            )
        )
    sv = stereo_views(found[0], found[1], cameras[0], cameras[1], target_symmetries(cols, rows))
    views = list(zip(sv.object_points, sv.image_points_l, sv.image_points_r, strict=True))
    names = [f"{pairs[i][0].name} / {pairs[i][1].name}" for i in sv.pairs]
    if len(views) < MIN_PAIRS:
        raise InvalidInputError(
            f"the {board} was found in both images of only {len(views)} of {len(pairs)} pairs; "
            f"need at least {MIN_PAIRS}"
        )
    res = calibrate_stereo(
        [v[0] for v in views],
        [v[1] for v in views],
        [v[2] for v in views],
        cameras[0],
        cameras[1],
        refine_intrinsics=not fix_intrinsics,
    )
    if not fix_intrinsics:
        docs = [
            _refined_doc(doc, camera, res.std[side])
            for doc, camera, side in zip(
                docs, (res.camera_l, res.camera_r), ("left", "right"), strict=True
            )
        ]
    write_stereo(out, stereo_to_dict(res, left=docs[0], right=docs[1]))
    written = [str(out)]
    if export == "opencv-yaml":
        export_stereo_opencv_yaml(res, out.with_suffix(".yaml"))
        written.append(str(out.with_suffix(".yaml")))
    typer.echo(summary(res, len(pairs), [(names[i], why) for i, why in res.rejected]))
    typer.echo(f"wrote {', '.join(written)}")
